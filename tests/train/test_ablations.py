"""Every ablation and implementation switch of config.py runs a tiny train of the stage it
affects, and changes what it says it changes."""

import pytest
import torch

from scanimate.body.skeleton import JOINT_INDEX, JOINT_NAMES
from scanimate.config import load_config
from scanimate.nets.pose_encoding import GlobalPoseEncoding, joint_rotation_features
from scanimate.train import skinning_losses as L
from scanimate.train.geometry import train_geometry
from scanimate.train.run import body_samples
from scanimate.train.skinning import loss_terms, make_batch, train_stage
from tests.runs import skinning_setup

SMALL = ["device=cpu", "skinning.net.widths=[16,16,16]", "skinning.scan_points=200",
         "skinning.body_points=200", "skinning.smooth_triangles=100", "skinning.batch_frames=2",
         "skinning.pretrain.epochs=1", "skinning.joint.epochs=1",
         "skinning.net.forward_prior=none", "skinning.net.inverse_prior=none",
         "geometry.iterations=2", "geometry.net.widths=[16,16,16,16]",
         "geometry.net.skip_layer=2", "geometry.net.num_freqs=2", "geometry.prior=none",
         "geometry.surface_points=100", "geometry.box_points=50",
         "geometry.perturbed_points=100", "geometry.batch_frames=1"]


def _setup(body_subject, *overrides):
    cfg = load_config("fast", [*SMALL, *overrides])
    run, subject, space, scans = skinning_setup(body_subject, cfg)
    torch.manual_seed(0)
    return cfg, run, subject, space, scans, run.build_skinning(subject, space, len(scans))


def _train(model, scans, stage, cfg):
    """A tiny train of one skinning stage (3 iterations: 6 frames in pairs); its losses."""
    history = []
    train_stage(model, scans, stage, cfg.skinning,
                on_step=lambda it, total, losses: history.append(losses))
    assert len(history) == 3
    return history


# --- skinning ---------------------------------------------------------------------------

@pytest.mark.parametrize("cycle", [True, False])
def test_cycle_switch_turns_both_cycle_terms_off(body_subject, cycle):
    cfg, _, _, _, scans, model = _setup(body_subject, f"skinning.cycle={cycle}")
    history = _train(model, scans, "joint", cfg)
    for losses in history:
        assert ("weight_cycle" in losses) == cycle and ("position_cycle" in losses) == cycle
        assert "smoothness" in losses  # the rest of stage 2 stays
    if cycle:
        assert all(h["weight_cycle"] > 0 and h["position_cycle"] > 0 for h in history)
    # the total is exactly the weighted sum of what was logged
    weights = cfg.skinning.joint.loss_weights(0.0)
    first = history[0]
    assert first["total"] == pytest.approx(sum(weights[k] * first[k] for k in weights
                                               if k in first), rel=1e-5)


def test_concave_exclusion_switch_keeps_concave_triangles_in_the_smoothness(body_subject):
    cfg, _, _, _, scans, model = _setup(body_subject)
    assert any(s.concave_faces.any() for s in scans)
    on = make_batch(scans[:2], model, cfg.skinning, seed=0, iteration=0)
    cfg.skinning.concave_exclusion = False
    off = make_batch(scans[:2], model, cfg.skinning, seed=0, iteration=0)
    assert torch.equal(on.corners, off.corners)  # the same triangles
    assert off.keep.all() and not on.keep.all()
    w = model.inverse_net(on.corners.flatten(1, 2), on.box, model.codes(on.index, on.pose))
    w = w.reshape(*on.corners.shape[:3], 24)
    assert L.smoothness_loss(w, on.keep).item() != L.smoothness_loss(w, off.keep).item()
    assert L.smoothness_loss(w, off.keep).item() == pytest.approx(L.smoothness_loss(w).item())
    _train(model, scans, "joint", cfg)


def test_inverse_mode_pose_regresses_the_code_from_the_pose(body_subject):
    cfg, _, _, _, scans, model = _setup(body_subject, "skinning.net.inverse_mode=pose")
    keys = set(model.state_dict())
    assert not any("latents" in k for k in keys) and any("pose_encoder" in k for k in keys)
    pose = torch.stack([scans[0].pose, scans[0].pose, scans[1].pose])
    codes = model.codes(torch.tensor([0, 1, 2]), pose)  # the indices are not read
    # one pose, one code (to rounding: batched kernels may round rows differently)
    assert torch.allclose(codes[0], codes[1], atol=1e-6)
    assert (codes[0] - codes[2]).abs().max() > 1e-3
    before = model.inverse_net.pose_encoder.weight.detach().clone()
    _train(model, scans, "pretrain", cfg)
    assert not torch.equal(before, model.inverse_net.pose_encoder.weight)
    latent_model = _setup(body_subject)[-1]
    assert latent_model.inverse_net.pose_encoder is None


def _cycle_gradients(model, scans, cfg):
    batch = make_batch(scans[:2], model, cfg.skinning, seed=0, iteration=0)
    terms = loss_terms(model, batch, "joint", cfg.skinning)
    model.zero_grad()
    (terms["weight_cycle"] + terms["position_cycle"]).backward()

    def norm(net):
        return sum(float(p.grad.abs().sum()) for p in net.parameters() if p.grad is not None)
    return norm(model.forward_net), norm(model.inverse_net)


@pytest.mark.parametrize("trains_forward", [True, False])
def test_cycle_trains_forward_switch_holds_g_c_out_of_the_cycle(body_subject, trains_forward):
    cfg, _, _, _, scans, model = _setup(body_subject,
                                        f"skinning.cycle_trains_forward={trains_forward}")
    forward, inverse = _cycle_gradients(model, scans, cfg)
    assert inverse > 0
    assert (forward > 0) == trains_forward
    _train(model, scans, "joint", cfg)


def test_forward_and_inverse_body_priors_start_at_the_bodys_weights(body_subject):
    cfg, _, subject, _, scans, plain = _setup(body_subject)
    _, _, _, _, _, prior = _setup(body_subject, "skinning.net.forward_prior=body",
                                  "skinning.net.inverse_prior=body")
    w_body = subject.body.tensor("weights")
    canonical = prior.canonical_body[None]
    assert prior.forward_net.prior_grid is not None and plain.forward_net.prior_grid is None
    l1 = (prior.forward_net(canonical)[0] - w_body).abs().sum(-1).mean()
    assert l1 < 0.1 < (plain.forward_net(canonical)[0] - w_body).abs().sum(-1).mean()
    scan = scans[0]
    x = scan.body_vertices[None]
    code = prior.codes(torch.tensor([0]), scan.pose[None])
    near = scan.nearest_body_weights(w_body, x[0])[None]
    # softmax(log max(w, 1e-6)): the prior up to the floor of its 23 zeros
    assert torch.allclose(prior.inverse_net(x, scan.box[None], code, near), near, atol=1e-4)
    with pytest.raises(ValueError, match="nearest"):
        prior.inverse_net(x, scan.box[None], code)
    cfg.skinning.net.forward_prior = cfg.skinning.net.inverse_prior = "body"
    history = _train(prior, scans, "pretrain", cfg)
    assert history[0]["body"] < 0.1  # E_B starts near 0 with the priors


# --- geometry ---------------------------------------------------------------------------

def _geometry(body_subject, *overrides):
    cfg, run, subject, space, _, skin = _setup(body_subject, *overrides)
    torch.manual_seed(0)
    model = run.build_geometry(subject, space)
    return cfg, model, skin.forward_net, body_samples(subject, space), (subject, space)


def _train_geometry(model, forward_net, samples, cfg):
    history = []
    train_geometry(model, forward_net, [samples], samples, cfg.geometry,
                   on_step=lambda it, total, losses: history.append(losses))
    assert len(history) == 2 and all(h["total"] > 0 for h in history)
    return history


@pytest.mark.parametrize("encoding", ["local", "global"])
def test_pose_encoding_switch(body_subject, encoding):
    cfg, model, forward_net, samples, _ = _geometry(body_subject,
                                                    f"geometry.pose_encoding={encoding}")
    pose = torch.zeros(1, 72)
    pose[0, 3 * 18 + 1] = -1.0  # the left elbow bends
    pose[0, 3 * 5] = 0.5  # the right knee
    feats = joint_rotation_features(pose)
    x = samples.corners[:400].mean(1)[None]  # canonical body points
    cond = model.condition(x, feats, forward_net)
    assert cond.shape == (1, 400, 92)
    if encoding == "global":
        assert isinstance(model.pose_encoding, GlobalPoseEncoding)
        assert torch.equal(cond, feats.flatten(1)[:, None].expand(1, 400, 92))
    else:
        # each point's vector is the features masked by M^T g^c(x): a point sees a joint only
        # as much as g^c links it to that joint's chain, so points differ
        w = forward_net(x)
        expected = (model.pose_encoding.joint_mask(w)[..., None] * feats[:, None]).flatten(-2)
        assert torch.allclose(cond, expected)
        assert (cond - cond[:, :1]).abs().max() > 1e-3
    _train_geometry(model, forward_net, samples, cfg)


@pytest.mark.parametrize("sees, joints", [("ancestors", {"left_knee", "left_hip"}),
                                           ("descendants", {"left_knee", "left_ankle",
                                                            "left_foot"})])
def test_pose_map_direction_switch(body_subject, sees, joints):
    """A point skinned to the left knee sees the joints above it (the ones that move it) or
    the ones below it (the authors' map), the root never having a feature."""
    cfg, model, forward_net, samples, _ = _geometry(body_subject,
                                                    f"geometry.pose_map_sees={sees}")
    w = torch.zeros(1, 1, 24)
    w[..., JOINT_INDEX["left_knee"]] = 1.0
    m = model.pose_encoding.joint_mask(w)[0, 0]
    assert {JOINT_NAMES[k + 1] for k in torch.nonzero(m).flatten().tolist()} == joints
    _train_geometry(model, forward_net, samples, cfg)


def test_geometry_body_prior_switch_starts_f_at_the_bodys_distance(body_subject):
    from scanimate.mesh.distance import MeshDistance

    cfg, model, forward_net, samples, (subject, space) = _geometry(body_subject,
                                                                   "geometry.prior=body")
    plain = _geometry(body_subject)[1]
    assert plain.body_distance is None and model.body_distance is not None
    g = torch.Generator().manual_seed(0)
    box = model.box
    x = (box[0] + torch.rand(1, 300, 3, generator=g) * (box[1] - box[0]))
    feats = torch.zeros(1, 23, 4)
    body = MeshDistance(subject.canonical_body(space.pose), subject.body.faces)
    expected = body(x[0])
    assert (model.sdf(x, feats, forward_net)[0] - expected).abs().max() < 2e-3
    assert (plain.sdf(x, feats, forward_net)[0] - expected).abs().max() > 0.05
    before = model.sdf(x, feats, forward_net).detach()
    _train_geometry(model, forward_net, samples, cfg)
    assert not torch.equal(before, model.sdf(x, feats, forward_net).detach())
