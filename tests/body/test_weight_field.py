import pytest
import torch

from scanimate.body.weight_field import body_weight_grid, grid_shape, sample_weight_grid
from scanimate.nets.skinning import ForwardSkinningNet, SkinningNetConfig

BOX = torch.tensor([[-1.0, -0.5, -0.25], [1.0, 0.5, 0.25]])


def two_blobs(joints: int = 3) -> tuple[torch.Tensor, torch.Tensor]:
    """Vertices around x = -0.6 skinned to joint 0, around x = +0.6 to joint 1."""
    g = torch.Generator().manual_seed(0)
    left = torch.randn(200, 3, generator=g) * 0.05 + torch.tensor([-0.6, 0.0, 0.0])
    right = torch.randn(200, 3, generator=g) * 0.05 + torch.tensor([0.6, 0.0, 0.0])
    weights = torch.zeros(400, joints)
    weights[:200, 0] = 1.0
    weights[200:, 1] = 1.0
    return torch.cat([left, right]), weights


def test_grid_shape_covers_the_box():
    assert grid_shape(BOX, 0.1) == (21, 11, 6)
    assert grid_shape(BOX, 10.0) == (2, 2, 2)


def test_grid_takes_the_nearest_body_weights_and_rows_sum_to_one():
    verts, weights = two_blobs()
    vol = body_weight_grid(verts, weights, BOX, 0.1)
    assert vol.shape == (21, 11, 6, 3)
    assert torch.allclose(vol.sum(-1), torch.ones(21, 11, 6), atol=1e-6)
    pts = torch.tensor([[-0.9, 0.2, 0.1], [-0.55, 0.0, 0.0], [0.7, -0.3, 0.0], [0.95, 0.4, -0.2]])
    w = sample_weight_grid(vol, BOX, pts)
    assert w.shape == (4, 3)
    assert torch.allclose(w[:2, 0], torch.ones(2), atol=1e-6)
    assert torch.allclose(w[2:, 1], torch.ones(2), atol=1e-6)
    assert float(w[:, 2].abs().max()) < 1e-7


def test_lookup_is_trilinear_and_clamps_outside():
    vol = torch.zeros(2, 2, 2, 2)
    vol[1, :, :, 0] = 1.0  # joint 0 grows along x from 0 at x = lo to 1 at x = hi
    vol[..., 1] = 1.0 - vol[..., 0]
    pts = torch.tensor([[-1.0, 0.0, 0.0], [-0.5, 0.3, 0.1], [0.0, 0.0, 0.0], [1.0, -0.5, 0.25],
                        [3.0, 0.0, 0.0], [-7.0, 2.0, 2.0]])
    w = sample_weight_grid(vol, BOX, pts)
    expected = torch.tensor([0.0, 0.25, 0.5, 1.0, 1.0, 0.0])
    assert torch.allclose(w[:, 0], expected, atol=1e-6)
    assert torch.allclose(w.sum(-1), torch.ones(6), atol=1e-6)


def test_lookup_is_differentiable_in_the_points():
    vol = torch.zeros(2, 2, 2, 2)
    vol[1, :, :, 0] = 1.0
    vol[..., 1] = 1.0 - vol[..., 0]
    x = torch.tensor([[0.1, 0.0, 0.0]], requires_grad=True)
    sample_weight_grid(vol, BOX, x)[0, 0].backward()
    # d w0 / dx = 1 / box width = 0.5; nothing along y or z
    assert torch.allclose(x.grad, torch.tensor([[0.5, 0.0, 0.0]]), atol=1e-5)


def test_forward_net_with_the_body_prior_starts_as_the_prior():
    # the net's own seed, not the global generator's state left by whichever tests ran
    # before: a few inits start where the saturated prior passes almost no gradient
    torch.manual_seed(0)
    verts, weights3 = two_blobs()
    weights = torch.zeros(400, 24)
    weights[:, :3] = weights3
    cfg = SkinningNetConfig(widths=(16, 16), forward_prior="body", prior_cell=0.05)
    box = torch.stack([verts.amin(0), verts.amax(0)])
    net = ForwardSkinningNet(box, cfg, verts, weights)
    assert "prior_grid" not in net.state_dict()
    x = verts[::7] + 0.01
    w = net(x)
    assert torch.allclose(w, net.prior(x), atol=1e-4)
    assert torch.allclose(w[: 200 // 7 + 1, 0], torch.ones(200 // 7 + 1), atol=1e-3)
    # the correction is learned: one step on a target moves the output
    target = torch.zeros_like(w)
    target[:, :2] = 0.5
    opt = torch.optim.Adam(net.parameters(), lr=0.05)
    for _ in range(20):
        opt.zero_grad()
        ((net(x) - target) ** 2).sum().backward()
        opt.step()
    assert float((net(x) - w).detach().abs().max()) > 0.1
    with pytest.raises(ValueError, match="body vertices"):
        ForwardSkinningNet(box, cfg)
    with pytest.raises(ValueError, match="forward_prior"):
        ForwardSkinningNet(box, SkinningNetConfig(forward_prior="nearest"), verts, weights)


def count_builds(monkeypatch, builder: str) -> list:
    """Empty the grid memo and count the calls of ``weight_field.<builder>`` from now on."""
    import scanimate.body.weight_field as wf

    built: list = []
    real = getattr(wf, builder)
    monkeypatch.setattr(wf, builder, lambda *a: built.append(1) or real(*a))
    monkeypatch.setattr(wf, "_GRIDS", type(wf._GRIDS)())
    return built


def test_a_repeated_grid_comes_from_the_memo_as_a_copy_and_new_inputs_are_rebuilt(monkeypatch):
    built = count_builds(monkeypatch, "_blend_onto_grid")
    verts, weights = two_blobs()
    first = body_weight_grid(verts, weights, BOX, 0.1)
    first.zero_()  # a caller's copy: changing it leaves the memo alone
    again = body_weight_grid(verts, weights, BOX, 0.1)
    assert len(built) == 1 and torch.allclose(again.sum(-1), torch.ones(21, 11, 6), atol=1e-6)
    moved = verts.clone()
    moved[:, 0] += 0.3
    other = body_weight_grid(moved, weights, BOX, 0.1)
    assert len(built) == 2 and not torch.equal(other, again)
    body_weight_grid(verts, weights, BOX, 0.2)
    assert len(built) == 3


# -- the diffused field (prior_field = "diffused") ------------------------------------------

LEGS_BOX = torch.tensor([[-0.4, -0.7, -0.2], [0.4, 0.3, 0.2]])
LEGS_CELL = 0.0201
"""Asked for; the box is then divided into nodes exactly 0.02 m apart on every axis."""


def two_legs() -> tuple[torch.Tensor, torch.Tensor]:
    """A pelvis row (joint 0) over two vertical legs, left at x = -0.1 (joint 1, left hip)
    and right at x = +0.1 (joint 2, right hip), 1 cm apart along y: (V, 3), (V, 3)."""
    ys = torch.arange(-0.5, 0.0, 0.01)
    legs = [torch.stack([torch.full_like(ys, x), ys, torch.zeros_like(ys)], -1)
            for x in (-0.1, 0.1)]
    xs = torch.arange(-0.1, 0.1001, 0.01)
    pelvis = torch.stack([xs, torch.full_like(xs, 0.02), torch.zeros_like(xs)], -1)
    verts = torch.cat([pelvis, *legs])
    weights = torch.zeros(len(verts), 3)
    weights[: len(pelvis), 0] = 1.0
    weights[len(pelvis): len(pelvis) + len(ys), 1] = 1.0
    weights[len(pelvis) + len(ys):, 2] = 1.0
    return verts, weights


def node(vol: torch.Tensor, x: float, y: float, z: float) -> torch.Tensor:
    """The (J,) row of the node at (x, y, z) of a grid over LEGS_BOX."""
    i, j, k = (round((c - float(lo)) / 0.02) for c, lo in zip((x, y, z), LEGS_BOX[0], strict=True))
    return vol[i, j, k]


def test_the_diffused_field_mixes_both_legs_between_them_where_the_nearest_takes_one():
    from scanimate.body.weight_field import diffused_weight_grid

    verts, weights = two_legs()
    near = body_weight_grid(verts, weights, LEGS_BOX, LEGS_CELL)
    diff = diffused_weight_grid(verts, weights, LEGS_BOX, LEGS_CELL, margin=0.03,
                                iterations=400)
    assert diff.shape == near.shape == (41, 51, 21, 3)
    # midway between the legs, 10 cm from each: an even mix of both hips
    mid = node(diff, 0.0, -0.3, 0.0)
    assert abs(float(mid[1] - mid[2])) < 0.01 and float(mid[1]) > 0.3
    # 2 cm off the mid-plane the nearest-vertex field is all right leg, the diffused one a
    # mix that leans right, and the lean grows with the position across the gap
    assert float(node(near, 0.02, -0.3, 0.0)[2]) > 0.99
    right = [float(node(diff, x, -0.3, 0.0)[2]) for x in (-0.06, -0.04, -0.02, 0.0, 0.02, 0.04,
                                                          0.06)]
    assert 0.5 < right[4] < 0.7 and all(b > a for a, b in zip(right, right[1:], strict=False))
    for x in (0.02, 0.06):  # mirror symmetry
        assert abs(float(node(diff, x, -0.3, 0.0)[2] - node(diff, -x, -0.3, 0.0)[1])) < 0.01
    # just under the pelvis, between the thighs, the pelvis has a share; far down it has less
    assert float(node(diff, 0.0, -0.04, 0.0)[0]) > 0.2 > float(node(diff, 0.0, -0.45, 0.0)[0])
    assert float(node(near, 0.0, -0.45, 0.0)[0]) < 1e-6


def test_the_diffused_field_is_the_nearest_one_near_the_body_and_harmonic_elsewhere():
    from pykdtree.kdtree import KDTree

    from scanimate.body.weight_field import diffused_weight_grid

    verts, weights = two_legs()
    margin = 0.03
    near = body_weight_grid(verts, weights, LEGS_BOX, LEGS_CELL)
    diff = diffused_weight_grid(verts, weights, LEGS_BOX, LEGS_CELL, margin=margin,
                                iterations=400)
    # rows are convex mixes
    assert float(diff.min()) >= 0.0
    assert torch.allclose(diff.sum(-1), torch.ones(diff.shape[:3]), atol=1e-5)
    axes = [torch.linspace(float(LEGS_BOX[0, i]), float(LEGS_BOX[1, i]), n)
            for i, n in enumerate(diff.shape[:3])]
    nodes = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    dist = torch.as_tensor(KDTree(verts.double().numpy()).query(nodes.double().numpy(), k=1)[0])
    held = (dist <= margin).reshape(diff.shape[:3])
    assert 0 < int(held.sum()) < held.numel() // 10
    assert torch.allclose(diff[held], near[held], atol=1e-6)
    # a free node away from the box's faces is the mean of its 6 neighbours (equal spacing)
    inner = torch.zeros_like(held)
    inner[1:-1, 1:-1, 1:-1] = True
    free = inner & ~held
    mean = sum(torch.roll(diff, s, a) for a in range(3) for s in (1, -1)) / 6
    assert float((diff - mean)[free].abs().max()) < 2e-3
    # and it is not the nearest field there
    assert float((diff - near)[free].abs().max()) > 0.3


def test_a_diffused_grid_is_memoised_by_all_its_inputs(monkeypatch):
    import scanimate.body.weight_field as wf

    built = count_builds(monkeypatch, "_diffuse_onto_grid")
    verts, weights = two_legs()
    first = wf.diffused_weight_grid(verts, weights, LEGS_BOX, 0.05, iterations=50)
    first.zero_()
    again = wf.diffused_weight_grid(verts, weights, LEGS_BOX, 0.05, iterations=50)
    assert len(built) == 1 and float(again.sum(-1).min()) > 0.99
    wf.diffused_weight_grid(verts, weights, LEGS_BOX, 0.05, margin=0.06, iterations=50)
    wf.diffused_weight_grid(verts, weights, LEGS_BOX, 0.05, iterations=40)
    assert len(built) == 3
    # the nearest grid of the same body is another entry
    assert not torch.equal(body_weight_grid(verts, weights, LEGS_BOX, 0.05), again)


def test_the_forward_net_reads_the_field_the_config_names():
    from scanimate.body.weight_field import diffused_weight_grid

    verts, weights3 = two_legs()
    weights = torch.zeros(len(verts), 24)
    weights[:, :3] = weights3
    cfg = SkinningNetConfig(widths=(8,), forward_prior="body", prior_cell=0.05,
                            prior_field="diffused", prior_diffusion_iterations=60)
    net = ForwardSkinningNet(LEGS_BOX, cfg, verts, weights)
    expected = diffused_weight_grid(verts, weights, LEGS_BOX, 0.05, 8, 0.03, 60)
    assert torch.equal(net.prior_grid, expected)
    nearest = ForwardSkinningNet(LEGS_BOX, SkinningNetConfig(
        widths=(8,), forward_prior="body", prior_cell=0.05), verts, weights)
    assert not torch.allclose(nearest.prior_grid, expected, atol=0.1)
    with pytest.raises(ValueError, match="prior_field"):
        ForwardSkinningNet(LEGS_BOX, SkinningNetConfig(forward_prior="body",
                                                       prior_field="smooth"), verts, weights)


def legs_and_arm() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`two_legs` with an arm hanging at x = 0.35 (left shoulder, joint 16), 24 joints:
    (V, 3) vertices, (V, 24) weights, the arm's (A, 3) vertices, and a (2, 3) box."""
    verts3, weights3 = two_legs()
    ys = torch.arange(-0.3, 0.0, 0.01)
    arm = torch.stack([torch.full_like(ys, 0.35), ys, torch.zeros_like(ys)], -1)
    verts = torch.cat([verts3, arm])
    weights = torch.zeros(len(verts), 24)
    weights[: len(verts3), :3] = weights3
    weights[len(verts3):, 16] = 1.0
    return verts, weights, arm, torch.tensor([[-0.4, -0.6, -0.2], [0.4, 0.1, 0.2]])


def test_the_pelvis_field_gives_cloth_far_from_the_legs_to_the_pelvis_and_nothing_else():
    from scanimate.body.weight_field import pelvis_weight_grid

    verts, weights, arm, box = legs_and_arm()
    near = body_weight_grid(verts, weights, box, LEGS_CELL)
    pelvis = pelvis_weight_grid(verts, weights, box, LEGS_CELL, margin=0.03)
    assert pelvis.shape == near.shape
    assert torch.allclose(pelvis.sum(-1), torch.ones(pelvis.shape[:3]), atol=1e-5)

    def at(vol, x, y, z):
        i, j, k = (round((c - float(lo)) / 0.02) for c, lo in zip((x, y, z), box[0],
                                                                   strict=True))
        return vol[i, j, k]

    # midway between the legs, 10 cm from each: the pelvis alone, where the nearest field
    # takes one leg or the other
    assert float(at(pelvis, 0.0, -0.3, 0.0)[0]) > 0.99
    assert float(at(near, 0.02, -0.3, 0.0)[2]) > 0.99
    # on and near a leg (within the margin): the body's weights unchanged
    for x in (0.1, 0.12):
        assert torch.allclose(at(pelvis, x, -0.3, 0.0), at(near, x, -0.3, 0.0))
    # 4 cm off a leg: a third of the way, 6 cm and more: all the way to the pelvis
    off = at(pelvis, 0.1, -0.3, 0.04)
    assert 0.2 < float(off[0]) < 0.45 and float(at(pelvis, 0.1, -0.3, 0.06)[0]) > 0.99
    # 10 cm off the arm: the arm's weights, not the pelvis's
    assert torch.allclose(at(pelvis, 0.35, -0.2, 0.1), at(near, 0.35, -0.2, 0.1))
    assert float(at(pelvis, 0.35, -0.2, 0.1)[16]) > 0.99


def test_the_legs_field_mixes_the_two_legs_by_distance_off_the_skin_and_nothing_else():
    from scanimate.body.weight_field import legs_weight_grid

    verts, weights, arm, box = legs_and_arm()
    near = body_weight_grid(verts, weights, box, LEGS_CELL)
    legs = legs_weight_grid(verts, weights, box, LEGS_CELL, margin=0.02)
    assert legs.shape == near.shape
    assert float(legs.min()) >= 0.0
    assert torch.allclose(legs.sum(-1), torch.ones(legs.shape[:3]), atol=1e-5)

    def at(vol, x, y, z):
        i, j, k = (round((c - float(lo)) / 0.02) for c, lo in zip((x, y, z), box[0],
                                                                   strict=True))
        return vol[i, j, k]

    # midway between the legs: half of each hip, where the nearest field takes one
    mid = at(legs, 0.0, -0.3, 0.0)
    assert abs(float(mid[1]) - 0.5) < 0.01 and abs(float(mid[2]) - 0.5) < 0.01
    assert float(at(near, 0.02, -0.3, 0.0)[2]) > 0.99
    # 2 cm right of the mid-plane (8 cm from the right leg, 12 from the left): 12 / 20 of
    # the right hip, and the share grows evenly across the gap
    right = [float(at(legs, x, -0.3, 0.0)[2]) for x in (-0.06, -0.04, -0.02, 0.0, 0.02, 0.04,
                                                         0.06)]
    assert abs(right[4] - 0.6) < 0.02
    assert all(abs(b - a - 0.1) < 0.02 for a, b in zip(right, right[1:], strict=False))
    # on a leg and within the margin of it, and outside the legs (beyond the right leg's
    # axis, 4 and 8 cm off it): the body's weights unchanged
    for x, z in ((0.1, 0.0), (0.12, 0.0), (0.14, 0.0), (0.18, 0.0), (0.14, 0.06)):
        assert torch.allclose(at(legs, x, -0.3, z), at(near, x, -0.3, z), atol=1e-6)
    # in front of the gap (6 cm in front of the legs' plane): the same mix as in it
    assert abs(float(at(legs, 0.02, -0.3, 0.06)[2]) - 0.6) < 0.02
    # 10 cm off the arm: the arm's weights
    assert torch.allclose(at(legs, 0.35, -0.2, 0.1), at(near, 0.35, -0.2, 0.1))
    # a body without legs keeps its weights everywhere
    armless = torch.zeros(len(arm), 24)
    armless[:, 16] = 1.0
    assert torch.equal(legs_weight_grid(arm, armless, box, LEGS_CELL),
                       body_weight_grid(arm, armless, box, LEGS_CELL))
