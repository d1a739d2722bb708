"""Each skinning loss on inputs where its value is known."""

import pytest
import torch

from scanimate.body import lbs, load_body_model, vitruvian_pose
from scanimate.train import skinning_losses as L


def _onehot(n, j):
    w = torch.zeros(1, n, 24)
    w[..., j] = 1.0
    return w


def test_body_and_prior_losses():
    a, b = _onehot(10, 0), _onehot(10, 1)
    assert L.body_loss(a, a[0]) == 0
    assert torch.isclose(L.body_loss(a, b[0]), torch.tensor(2.0))  # 1^2 + 1^2 per point
    assert torch.isclose(L.scan_prior_loss(a, 0.5 * a + 0.5 * b), torch.tensor(0.5))


def test_sparsity_is_one_for_one_hot_and_larger_when_spread():
    assert torch.isclose(L.sparsity_loss(_onehot(5, 3)), torch.tensor(1.0))
    uniform = torch.full((1, 5, 24), 1 / 24)
    assert torch.isclose(L.sparsity_loss(uniform), torch.tensor(24 * (1 / 24) ** 0.8))


def test_sparsity_power_is_read():
    import inspect

    from scanimate.config import SkinningConfig

    uniform = torch.full((1, 5, 24), 1 / 24)
    half = L.sparsity_loss(uniform, power=0.5)
    assert torch.isclose(half, torch.tensor(24 ** 0.5))  # 24 * (1/24)^0.5
    assert not torch.isclose(half, L.sparsity_loss(uniform))
    assert torch.isclose(L.sparsity_loss(uniform, power=1.0), torch.tensor(1.0))
    # the config key's default is the function's (0.8)
    default = inspect.signature(L.sparsity_loss).parameters["power"].default
    assert SkinningConfig().sparsity_power == default == 0.8


def test_smoothness_and_concave_exclusion():
    same = _onehot(6, 2).reshape(1, 2, 3, 24)
    assert L.smoothness_loss(same) == 0
    mixed = torch.cat([_onehot(1, 0), _onehot(1, 1), _onehot(1, 1)], 1).reshape(1, 1, 3, 24)
    both = torch.cat([same[:, :1], mixed], dim=1)  # one smooth, one jumpy triangle
    assert torch.isclose(L.smoothness_loss(mixed), torch.tensor(4.0))
    keep = torch.tensor([[True, False]])
    assert L.smoothness_loss(both, keep) == 0
    assert torch.isclose(L.smoothness_loss(both), torch.tensor(2.0))


def test_latent_loss():
    assert torch.isclose(L.latent_loss(torch.tensor([[3.0, 4.0], [0.0, 0.0]])), torch.tensor(2.5))


def test_cycle_terms_for_a_rigid_pose_with_the_body_and_a_pelvis_only_forward_field():
    """A root-only pose and g^s = the body weights: x_c is the canonical body. With g^c = the
    body weights too, both cycles vanish. With g^c putting all the weight on the pelvis, the
    weight cycle is mean_v sum_j (delta_j0 - w_vj)^2 and the position cycle is the L1 distance
    between T_0 x_c and the posed vertex, both written out below vertex by vertex; the latter
    is zero where no leg joint carries weight (the canonical pose only turns the hips)."""
    body = load_body_model("anny24-small")
    canon = torch.as_tensor(vitruvian_pose(), dtype=torch.float32)
    _, joints = body.shape()
    pose = torch.zeros(1, 72)
    pose[0, :3] = torch.tensor([0.3, -0.5, 0.2])
    t = lbs.bone_transforms(pose, joints[0], body.parents, canon)
    w = body.tensor("weights")[None]
    canonical_body = body.canonical().vertices
    posed = lbs.lbs(canonical_body, w, t)
    x_c = lbs.inverse_lbs(posed, w, t)
    assert (x_c - canonical_body).abs().max() < 1e-5
    assert L.position_cycle_loss(lbs.lbs(x_c, w, t), posed) < 1e-6
    # g^c = the pelvis everywhere
    num_v = w.shape[1]
    pelvis = _onehot(num_v, 0)
    wv = w[0].double().numpy()
    by_hand = sum(sum(((1.0 if j == 0 else 0.0) - wv[v, j]) ** 2 for j in range(24))
                  for v in range(num_v)) / num_v
    assert by_hand > 0.5  # most vertices are not the pelvis's
    assert L.weight_cycle_loss(pelvis, w).item() == pytest.approx(by_hand, rel=1e-5)
    assert L.weight_cycle_loss(w, pelvis).item() == pytest.approx(by_hand, rel=1e-5)
    reposed = lbs.lbs(x_c, pelvis, t)
    t0 = t[0, 0].double().numpy()
    xc, xp = x_c[0].double().numpy(), posed[0].double().numpy()
    l1 = [sum(abs(sum(t0[r, c] * xc[v, c] for c in range(3)) + t0[r, 3] - xp[v, r])
              for r in range(3)) for v in range(num_v)]
    legs = torch.as_tensor(wv[:, [1, 2, 4, 5, 7, 8, 10, 11]].sum(1) > 1e-6)
    assert 0.2 < legs.float().mean() < 0.6
    assert L.position_cycle_loss(reposed, posed).item() == pytest.approx(sum(l1) / num_v,
                                                                        rel=1e-4)
    assert L.position_cycle_loss(reposed[:, ~legs], posed[:, ~legs]) < 1e-5
    assert L.position_cycle_loss(reposed[:, legs], posed[:, legs]) > 0.05  # 5 cm and more
    # and the smallest case: two points, one wrong joint and one right blend
    a = torch.zeros(1, 2, 24)
    b = torch.zeros(1, 2, 24)
    a[0, 0, 0], b[0, 0, 1] = 1.0, 1.0  # (1 - 0)^2 + (0 - 1)^2 = 2
    a[0, 1, :2], b[0, 1, :2] = 0.5, 0.5  # 0
    assert L.weight_cycle_loss(a, b).item() == 1.0


def test_position_cycle_detects_wrong_weights():
    body = load_body_model("anny24-small")
    _, joints = body.shape()
    pose = torch.zeros(1, 72)
    pose[0, 18 * 3 + 1] = -1.2  # bend the left elbow
    t = lbs.bone_transforms(pose, joints[0], body.parents)
    x = torch.as_tensor(body.v_template)[None]
    w = body.tensor("weights")[None]
    x_c = lbs.inverse_lbs(x, w, t)
    wrong = _onehot(x.shape[1], 0)
    assert L.position_cycle_loss(lbs.lbs(x_c, w, t), x) < 1e-5
    assert L.position_cycle_loss(lbs.lbs(x_c, wrong, t), x) > 1e-3


def test_total_loss_skips_zero_weights():
    terms = {"a": torch.tensor(2.0), "b": torch.tensor(3.0)}
    assert L.total_loss(terms, {"a": 1.0, "b": 0.0}) == 2.0
    assert L.total_loss(terms, {"a": 1.0, "b": 2.0}) == 8.0
