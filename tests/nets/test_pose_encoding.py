import math

import numpy as np
import pytest
import torch

from scanimate.body import lbs
from scanimate.body.skeleton import JOINT_INDEX, PARENTS, ancestors
from scanimate.nets.pose_encoding import (
    GlobalPoseEncoding,
    LocalPoseEncoding,
    ancestor_map,
    joint_rotation_features,
)


def _random_pose(batch: int, seed: int = 0) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return 0.8 * torch.randn(batch, 72, generator=gen)


def _blocks(encoding: torch.Tensor) -> torch.Tensor:
    """(..., 92) -> (..., 23) max |value| per joint block."""
    return encoding.reshape(*encoding.shape[:-1], 23, 4).abs().amax(-1)


def test_rotation_features_are_quaternion_minus_identity():
    pose = _random_pose(3)
    feat = joint_rotation_features(pose)
    assert feat.shape == (3, 23, 4)
    # unit quaternion: |(xyz, w + 1)| = 1
    quat = feat.clone()
    quat[..., 3] += 1.0
    assert torch.allclose(quat.norm(dim=-1), torch.ones(3, 23), atol=1e-6)
    # rotating by the quaternion equals the axis-angle rotation matrix
    rot = lbs.pose_to_matrices(pose)[:, 1:]
    x, y, z, w = quat.unbind(-1)
    r00 = 1 - 2 * (y * y + z * z)
    r01 = 2 * (x * y - z * w)
    r12 = 2 * (y * z - x * w)
    assert torch.allclose(rot[..., 0, 0], r00, atol=1e-5)
    assert torch.allclose(rot[..., 0, 1], r01, atol=1e-5)
    assert torch.allclose(rot[..., 1, 2], r12, atol=1e-5)


def test_rotation_features_known_value_and_rest():
    pose = torch.zeros(1, 24, 3)
    pose[0, 4] = torch.tensor([0.0, 0.0, math.pi / 2])
    feat = joint_rotation_features(pose)
    expected = torch.tensor([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4) - 1])
    assert torch.allclose(feat[0, 3], expected, atol=1e-6)
    assert torch.count_nonzero(feat[0, torch.arange(23) != 3]) == 0
    zero = torch.zeros(2, 72, requires_grad=True)
    out = joint_rotation_features(zero)
    assert torch.count_nonzero(out) == 0
    (grad,) = torch.autograd.grad(out[..., :3].sum(), zero)
    assert torch.isfinite(grad).all() and torch.allclose(grad[:, 3:], torch.full((2, 69), 0.5))


def test_ancestor_map_structure_and_normalisation():
    m = ancestor_map()
    assert m.shape == (24, 23)
    assert torch.allclose(m.sum(0), torch.ones(23))
    knee = JOINT_INDEX["left_knee"]
    hip = JOINT_INDEX["left_hip"]
    row = m[knee]
    assert set(torch.nonzero(row).flatten().tolist()) == {knee - 1, hip - 1}
    assert m[0].count_nonzero() == 0  # the root has no feature and no ancestors
    # levels bounds the chain: the left hand sees itself and 4 ancestors (wrist..collar)
    hand = JOINT_INDEX["left_hand"]
    seen = {k + 1 for k in torch.nonzero(m[hand]).flatten().tolist()}
    assert seen == {hand, *ancestors(hand)[:4]}
    seen3 = {k + 1 for k in torch.nonzero(ancestor_map(levels=3)[hand]).flatten().tolist()}
    assert seen3 == {hand, *ancestors(hand)[:3]}


def test_descendant_reading_is_the_transpose_relation():
    anc = ancestor_map(sees="ancestors") > 0
    desc = ancestor_map(sees="descendants") > 0
    # desc[i, k]: joint i is in the chain of joint k+1  <=>  anc[k+1, i-1] for non-root i
    assert torch.equal(desc[1:], anc[1:].T)
    assert torch.allclose(ancestor_map(sees="descendants").sum(0), torch.ones(23))
    knee = JOINT_INDEX["left_knee"]
    seen = {k + 1 for k in torch.nonzero(desc[knee]).flatten().tolist()}
    assert seen == {knee, JOINT_INDEX["left_ankle"], JOINT_INDEX["left_foot"]}


def test_ancestor_map_rejects_bad_input():
    with pytest.raises(ValueError):
        ancestor_map(levels=-1)
    with pytest.raises(ValueError):
        ancestor_map(sees="siblings")
    with pytest.raises(ValueError):
        ancestor_map(parents=np.roll(PARENTS, 1))


def test_local_encoding_knee_point_sees_only_its_chain():
    enc = LocalPoseEncoding()
    assert enc.out_dim == 92
    pose = _random_pose(2, seed=1)
    feat = joint_rotation_features(pose)
    weights = torch.softmax(torch.randn(2, 5, 24), dim=-1)
    weights[:, 0] = 0.0
    weights[:, 0, JOINT_INDEX["left_knee"]] = 1.0
    out = enc(weights, feat)
    assert out.shape == (2, 5, 92)
    nonzero = set(torch.nonzero(_blocks(out[0, 0]) > 0).flatten().tolist())
    assert nonzero == {JOINT_INDEX["left_knee"] - 1, JOINT_INDEX["left_hip"] - 1}
    # blocks are scaled copies of the joint features
    k = JOINT_INDEX["left_knee"] - 1
    scale = enc.pose_map[JOINT_INDEX["left_knee"], k]
    assert torch.allclose(out[:, 0].reshape(2, 23, 4)[:, k], scale * feat[:, k])


def test_global_encoding_same_for_every_point_and_zero_at_rest():
    pose = _random_pose(2, seed=2)
    feat = joint_rotation_features(pose)
    weights = torch.softmax(torch.randn(2, 7, 24), dim=-1)
    glob = GlobalPoseEncoding()
    out = glob(weights, feat)
    assert glob.out_dim == 92 and out.shape == (2, 7, 92)
    assert torch.equal(out[:, 0], out[:, 6]) and torch.equal(out[:, 0], feat.flatten(1))
    rest = joint_rotation_features(torch.zeros(2, 72))
    assert torch.count_nonzero(glob(weights, rest)) == 0
    assert torch.count_nonzero(LocalPoseEncoding()(weights, rest)) == 0


def test_encodings_validate_shapes():
    with pytest.raises(ValueError):
        LocalPoseEncoding()(torch.zeros(2, 5, 24), torch.zeros(3, 23, 4))
    with pytest.raises(ValueError):
        GlobalPoseEncoding()(torch.zeros(2, 5, 24), torch.zeros(2, 23, 3))


# A small known tree: 0 root; 1 under 0; 2 under 1; 3 under 2; 4 under 1.
SMALL_TREE = np.array([-1, 0, 1, 2, 1])


def test_descendants_map_on_a_small_tree_one_level():
    # column k (joint k + 1) holds joint k + 1 and its parent, each 1/2
    expected = torch.tensor([[0.5, 0.0, 0.0, 0.0],
                             [0.5, 0.5, 0.0, 0.5],
                             [0.0, 0.5, 0.5, 0.0],
                             [0.0, 0.0, 0.5, 0.0],
                             [0.0, 0.0, 0.0, 0.5]])
    m = ancestor_map(SMALL_TREE, levels=1, sees="descendants")
    assert torch.allclose(m, expected)
    # a point weighted to joint 1 sees joint 1 and the joints just below it, 2 and 4
    assert {k + 1 for k in torch.nonzero(m[1]).flatten().tolist()} == {1, 2, 4}


def test_ancestors_map_on_a_small_tree_one_level():
    # row i holds joint i and its parent (never the root); columns normalised
    expected = torch.tensor([[0.0, 0.0, 0.0, 0.0],
                             [1 / 3, 0.0, 0.0, 0.0],
                             [1 / 3, 0.5, 0.0, 0.0],
                             [0.0, 0.5, 1.0, 0.0],
                             [1 / 3, 0.0, 0.0, 1.0]])
    m = ancestor_map(SMALL_TREE, levels=1, sees="ancestors")
    assert torch.allclose(m, expected)
    assert {k + 1 for k in torch.nonzero(m[3]).flatten().tolist()} == {2, 3}


def _authors_both_map(parents: np.ndarray, levels: int) -> torch.Tensor:
    """Naive reference of the authors' convention ('both'): column k gets joint k + 1, then
    walks up to ``levels`` parents (the root included, then stops); columns sum to 1."""
    num = len(parents)
    m = torch.zeros(num, num - 1, dtype=torch.float64)
    for k in range(num - 1):
        joint = k + 1
        m[joint, k] = 1.0
        up = int(parents[joint])
        steps = 0
        while up >= 0 and steps < levels:
            m[up, k] = 1.0
            up = int(parents[up])
            steps += 1
    return (m / m.sum(0, keepdim=True)).float()


@pytest.mark.parametrize("levels", [1, 4])
def test_descendants_map_is_the_authors_convention_on_smpl(levels):
    assert torch.allclose(ancestor_map(levels=levels, sees="descendants"),
                          _authors_both_map(PARENTS, levels))
    # and the other direction is not
    assert not torch.allclose(ancestor_map(levels=levels, sees="ancestors"),
                              _authors_both_map(PARENTS, levels))


def test_the_legs_map_shows_a_point_of_either_leg_both_legs_and_nothing_else():
    from scanimate.body.weight_field import LEG_JOINTS as LEG_CHAIN_JOINTS

    legs = ancestor_map(levels=4, sees="legs")
    ancestors = ancestor_map(levels=4, sees="ancestors")
    seen = {i: {k + 1 for k in torch.nonzero(legs[i]).flatten().tolist()} for i in range(24)}
    for i in LEG_CHAIN_JOINTS:  # a left-knee point sees the right ankle too
        assert seen[i] == set(LEG_CHAIN_JOINTS)
    for i in set(range(24)) - set(LEG_CHAIN_JOINTS):  # the rest read as "ancestors"
        assert seen[i] == {k + 1 for k in torch.nonzero(ancestors[i]).flatten().tolist()}
    assert torch.allclose(legs.sum(0), torch.ones(23))


def _geometry_model(**keys):
    from scanimate.config import GeometryConfig, SDFNetConfig
    from scanimate.models.geometry import GeometryModel

    cfg = GeometryConfig(net=SDFNetConfig(widths=(8, 8), skip_layer=None), **keys)
    return GeometryModel(torch.tensor([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]]), cfg)


def test_geometry_model_reads_the_pose_map_keys():
    for sees in ("ancestors", "descendants", "legs"):
        for levels in (1, 4):
            model = _geometry_model(pose_map_sees=sees, pose_map_levels=levels)
            assert torch.equal(model.pose_encoding.pose_map,
                               ancestor_map(levels=levels, sees=sees))
    default = _geometry_model().pose_encoding.pose_map
    assert torch.equal(default, ancestor_map(sees="descendants", levels=4))
    with pytest.raises(ValueError, match="sees"):
        _geometry_model(pose_map_sees="siblings")


def test_presets_and_old_runs_get_their_pose_map_direction():
    from scanimate.config import from_yaml, load_config, to_yaml

    assert load_config("paper").geometry.pose_map_sees == "descendants"
    assert load_config("fast").geometry.pose_map_sees == "ancestors"
    # cloth between the legs: the paper preset keeps the paper's settings for it; the fast
    # preset gives it the global encoding (and the leg-mixed weights, tests/train/
    # test_bridged_run.py), which a subject without such cloth never sees
    paper, fast = load_config("paper"), load_config("fast")
    assert paper.geometry.bridged_pose_encoding is None
    assert paper.skinning.net.bridged_prior_field is None
    assert paper.geometry.bridged_motion_lags is None
    assert fast.geometry.bridged_pose_encoding == "global"
    assert fast.skinning.net.bridged_prior_field == "legs"
    assert fast.geometry.pose_encoding == "local" and not fast.geometry.motion_lags
    # a run written before the key existed used "ancestors"; a new run keeps what it wrote
    assert from_yaml("geometry:\n  iterations: 3\n").geometry.pose_map_sees == "ancestors"
    assert from_yaml(to_yaml(load_config("paper"))).geometry.pose_map_sees == "descendants"
