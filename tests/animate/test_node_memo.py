"""NodeMemo: values at grid nodes computed once, other points computed every time."""

import numpy as np
import torch

from scanimate.animate.node_memo import NodeMemo

BOX = np.array([[-1.0, -0.5, -0.25], [1.0, 0.5, 0.25]])
CELLS = (8, 4, 2)


def nodes(ijk: np.ndarray) -> torch.Tensor:
    step = (BOX[1] - BOX[0]) / np.array(CELLS)
    return torch.as_tensor(BOX[0] + ijk * step, dtype=torch.float32)


def field(points: torch.Tensor) -> torch.Tensor:
    """(M, 3) -> (M, 2): something that depends on position only."""
    return torch.stack([points.sum(1), (points ** 2).sum(1)], dim=1)


class Counting:
    def __init__(self) -> None:
        self.points = 0

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        self.points += len(points)
        return field(points)


def test_node_keys_name_each_node_once_and_reject_points_off_the_grid():
    memo = NodeMemo(BOX, CELLS)
    ijk = np.stack(np.indices((9, 5, 3)).reshape(3, -1), axis=1)
    keys = memo.node_keys(nodes(ijk).numpy())
    assert sorted(keys.tolist()) == list(range(9 * 5 * 3))
    off = nodes(ijk[:5] + 0.3).numpy()
    outside = nodes(np.array([[9, 0, 0], [-1, 2, 1]])).numpy()
    assert (memo.node_keys(off) == -1).all()
    assert (memo.node_keys(outside) == -1).all()


def test_nodes_are_computed_once_and_answers_equal_the_function():
    rng = np.random.default_rng(0)
    memo, fn = NodeMemo(BOX, CELLS), Counting()
    seen: set[tuple[int, ...]] = set()
    for _ in range(6):  # batches in random order, with repeats inside and across batches
        ijk = rng.integers(0, [9, 5, 3], size=(40, 3))
        points = nodes(ijk)
        got = memo(points, fn)
        assert torch.allclose(got, field(points), atol=1e-6)
        seen |= {tuple(r) for r in ijk}
        assert fn.points <= len(seen) + 40  # a batch computes at most its own repeats again
    assert len(memo) == len(seen)
    before = fn.points
    ijk = np.array(sorted(seen))
    assert torch.allclose(memo(nodes(ijk), fn), field(nodes(ijk)), atol=1e-6)
    assert fn.points == before  # every node known: nothing computed
    assert memo.reused >= len(seen)


def test_points_off_the_grid_are_computed_every_time_and_not_kept():
    memo, fn = NodeMemo(BOX, CELLS), Counting()
    points = torch.tensor([[0.1, 0.05, 0.01], [0.33, -0.2, 0.1]])
    for _ in range(2):
        assert torch.allclose(memo(points, fn), field(points))
    assert fn.points == 4 and len(memo) == 0


def test_a_full_memo_starts_over_instead_of_growing():
    memo, fn = NodeMemo(BOX, CELLS, max_entries=10), Counting()
    first = nodes(np.array([[i, 0, 0] for i in range(8)]))
    second = nodes(np.array([[i, 1, 0] for i in range(8)]))
    memo(first, fn)
    got = memo(second, fn)
    assert len(memo) == 8 and torch.allclose(got, field(second))
    memo(second, fn)
    assert fn.points == 16
