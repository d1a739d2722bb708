"""Training the skinning fields on a tiny subject."""

import numpy as np
import pytest
import torch

from scanimate.cli import main
from scanimate.config import load_config
from scanimate.train.skinning import train_stage
from tests.runs import skinning_setup


@pytest.fixture(scope="module")
def tiny(body_subject):
    cfg = load_config("fast", ["skinning.net.widths=[64,64,64]", "skinning.scan_points=500",
                               "skinning.body_points=500", "skinning.smooth_triangles=200",
                               "skinning.batch_frames=2",
                               # the paper's nets and schedule (the fast preset has body
                               # priors and decays once, at 90 %)
                               "skinning.net.forward_prior=none",
                               "skinning.net.inverse_prior=none",
                               "skinning.pretrain.lr_milestones=[0.5,0.75]",
                               "skinning.joint.lr_milestones=[0.5,0.75]"])
    run, subject, space, scans = skinning_setup(body_subject, cfg)
    return cfg, (run, subject, space), scans


def _run(stage, cfg, subject, scans, epochs, model=None, precision=None):
    torch.manual_seed(0)
    getattr(cfg.skinning, stage).epochs = epochs
    run, subj, space = subject
    model = model or run.build_skinning(subj, space, len(scans))
    history = []
    train_stage(model, scans, stage, cfg.skinning, seed=0,
                on_step=lambda it, total, losses: history.append(losses), precision=precision)
    return model, history


def test_bf16_matrix_products_train_like_float32(tiny):
    """precision=bf16 (whatever the CPU): the same schedule lowers the losses as float32 does,
    to about the same values, and the nets' outputs stay float32."""
    cfg, subject, scans = tiny
    _, f32 = _run("pretrain", cfg, subject, scans, epochs=20)
    model, b16 = _run("pretrain", cfg, subject, scans, epochs=20, precision=torch.bfloat16)
    assert f32[-1] != b16[-1]  # bf16 was used
    for key in ("body", "scan_prior", "total"):
        first, last = _window_means(b16, key, n=10)
        assert last < 0.8 * first, (key, first, last)
        assert last == pytest.approx(_window_means(f32, key, n=10)[1], rel=0.2), key
    assert model.forward_net(scans[0].vertices[None, :50]).dtype == torch.float32


def _window_means(history, key, n=20):
    vals = [h[key] for h in history]
    return float(np.mean(vals[:n])), float(np.mean(vals[-n:]))


def test_a_few_hundred_iterations_lower_every_active_loss(tiny):
    cfg, subject, scans = tiny
    model, pre = _run("pretrain", cfg, subject, scans, epochs=70)  # 210 iterations
    assert len(pre) == 210
    for key in ("body", "scan_prior", "total"):
        first, last = _window_means(pre, key)
        assert last < 0.8 * first, (key, first, last)
    state = {k: v.clone() for k, v in model.state_dict().items()}
    model, joint = _run("joint", cfg, subject, scans, epochs=70, model=model)
    for key in ("weight_cycle", "position_cycle", "body", "scan_prior"):
        first, last = _window_means(joint, key)
        assert last < first, (key, first, last)
    # learning rate decayed twice (x0.1 at 1/2 and 3/4)
    assert joint[-1]["lr"] == pytest.approx(cfg.skinning.joint.lr * 0.01)
    # E_Sm starts near its floor after pretraining (the nets are smooth), so check that it acts:
    # the same stage without it ends less smooth
    model.load_state_dict(state)
    cfg.skinning.joint.smoothness = 1e-9  # off in effect, but still computed and logged
    _, unsmoothed = _run("joint", cfg, subject, scans, epochs=70, model=model)
    cfg.skinning.joint.smoothness = 0.1
    assert _window_means(joint, "smoothness")[1] < _window_means(unsmoothed, "smoothness")[1]


def test_nets_with_body_priors_learn_their_corrections(tiny):
    cfg, subject, scans = tiny
    cfg.skinning.net.forward_prior = cfg.skinning.net.inverse_prior = "body"
    try:
        model, pre = _run("pretrain", cfg, subject, scans, epochs=30)
        # g^s starts at its prior, so E_S starts at 0; g^c's grid is blurred at the body
        # vertices, which E_B corrects
        assert pre[0]["scan_prior"] < 1e-6
        first, last = _window_means(pre, "body", n=10)
        assert last < 0.8 * first, (first, last)
        _, joint = _run("joint", cfg, subject, scans, epochs=40, model=model)
        for key in ("weight_cycle", "position_cycle"):
            first, last = _window_means(joint, key, n=10)
            assert last < first, (key, first, last)
    finally:
        cfg.skinning.net.forward_prior = cfg.skinning.net.inverse_prior = "none"


def test_cycle_can_train_the_inverse_net_alone(tiny):
    from scanimate.train.skinning import loss_terms, make_batch

    cfg, subject, scans = tiny
    torch.manual_seed(0)
    model = subject[0].build_skinning(subject[1], subject[2], len(scans))
    batch = make_batch(scans[:2], model, cfg.skinning, seed=0, iteration=0)

    def cycle_grads(trains_forward):
        cfg.skinning.cycle_trains_forward = trains_forward
        model.zero_grad()
        terms = loss_terms(model, batch, "joint", cfg.skinning)
        (terms["weight_cycle"] + terms["position_cycle"]).backward()
        norm = lambda net: sum(float(p.grad.abs().sum()) for p in net.parameters()  # noqa: E731
                               if p.grad is not None)
        return norm(model.forward_net), norm(model.inverse_net), terms

    try:
        fwd_both, inv_both, terms_both = cycle_grads(True)
        fwd_held, inv_held, terms_held = cycle_grads(False)
    finally:
        cfg.skinning.cycle_trains_forward = True
    assert fwd_both > 0 and inv_both > 0
    assert fwd_held == 0 and inv_held > 0
    # the same values: only where the gradients go changes
    assert terms_held["position_cycle"].item() == pytest.approx(terms_both["position_cycle"].item())


def test_same_seed_same_result(tiny):
    cfg, subject, scans = tiny
    _, a = _run("pretrain", cfg, subject, scans, epochs=3)
    _, b = _run("pretrain", cfg, subject, scans, epochs=3)
    assert a[-1] == b[-1]


def test_train_cli_writes_run_dir_and_refuses_overwrite(body_subject, tmp_path, capsys):
    run = tmp_path / "run"
    args = ["train", str(body_subject), "--out", str(run), "--quiet", "--stages", "skinning",
            "skinning.pretrain.epochs=1", "skinning.joint.epochs=1",
            "skinning.net.widths=[32,32,32]", "skinning.scan_points=300",
            "skinning.body_points=300"]
    assert main(args) == 0
    assert (run / "config.yaml").is_file() and (run / "checkpoints" / "skinning.pt").is_file()
    canon = sorted((run / "canonical").glob("*.mesh.npz"))
    assert len(canon) == 6 and len(list((run / "canonical").glob("*.keep.npz"))) == 6
    capsys.readouterr()
    assert main(args) == 2  # exists, no --resume/--force
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--resume" in err[0]
    assert main(args + ["--resume"]) == 0
    assert "already complete" in capsys.readouterr().out
    assert main(args + ["skinning.nope=3", "--force"]) == 2


def test_a_batch_is_its_cpu_draws_gathered_from_the_scans(tiny):
    """make_batch = draw_samples (CPU, seeded) + gathers: the points lie at the drawn
    barycentric weights of the drawn faces, their weights are the nearest body vertex's, and
    the batch does not depend on whether the caller passes the scans' device copies."""
    from pykdtree.kdtree import KDTree

    from scanimate.mesh.nearest import nearest_vertex_brute_force
    from scanimate.train.skinning import draw_samples, make_batch

    cfg, subject, scans = tiny
    model = subject[0].build_skinning(subject[1], subject[2], len(scans))
    frames = scans[1:3]
    batch = make_batch(frames, model, cfg.skinning, seed=4, iteration=9)
    again = make_batch(frames, model, cfg.skinning, seed=4, iteration=9,
                       on_device=[s.to("cpu") for s in frames])
    assert torch.equal(batch.points, again.points) and torch.equal(batch.keep, again.keep)
    draws = draw_samples(frames, model.body_weights.shape[0], cfg.skinning, 4, 9)
    weights = model.body_weights
    for k, s in enumerate(frames):
        corners = s.vertices[s.faces[draws.faces[k]]]
        expected = (draws.bary[k][:, :, None] * corners).sum(1)
        assert torch.allclose(batch.points[k], expected, atol=1e-6)
        _, idx = KDTree(s.body_vertices.double().numpy()).query(
            batch.points[k].double().numpy(), k=1)
        assert torch.equal(batch.nearest_weights[k], weights[torch.as_tensor(idx.astype(int))])
        # the search a GPU runs picks the same vertices
        brute = nearest_vertex_brute_force(batch.points[k], s.body_vertices)
        assert (brute.numpy() == idx).mean() > 0.999
        assert torch.equal(batch.corners[k], s.vertices[s.faces[draws.triangles[k]]])
    other = make_batch(frames, model, cfg.skinning, seed=4, iteration=10)
    assert not torch.equal(batch.points, other.points)


def test_the_diffused_prior_is_the_batch_target_and_the_inverse_nets_prior(body_subject):
    """With prior_field=diffused, a batch's E_S target and g^s's priors (at the points and the
    smoothness corners) are SkinningModel.body_prior's, and g^s starts at its prior, so E_S
    starts at 0. The scans lie 1 cm off the body: with a 5 mm margin they are in the
    diffused field."""
    from scanimate.train.skinning import loss_terms, make_batch

    cfg = load_config("fast", ["skinning.net.widths=[16]", "skinning.scan_points=200",
                               "skinning.body_points=200", "skinning.smooth_triangles=50",
                               "skinning.net.prior_field=diffused",
                               "skinning.net.prior_cell=0.05",
                               "skinning.net.prior_diffusion_margin=0.005",
                               "skinning.net.prior_diffusion_iterations=50"])
    run, subject, space, scans = skinning_setup(body_subject, cfg)
    model = run.build_skinning(subject, space, len(scans))
    frames = scans[:2]
    batch = make_batch(frames, model, cfg.skinning, seed=0, iteration=0)
    moved = 0.0
    for k, s in enumerate(frames):
        assert torch.equal(batch.nearest_weights[k], model.body_prior(s, batch.points[k]))
        corners = batch.corners[k].reshape(-1, 3)
        assert torch.equal(batch.corner_weights[k].reshape(-1, 24), model.body_prior(s, corners))
        nearest = s.nearest_body_weights(model.body_weights, batch.points[k])
        moved = max(moved, float((batch.nearest_weights[k] - nearest).abs().max()))
    assert moved > 0.05
    terms = loss_terms(model, batch, "pretrain", cfg.skinning)
    assert float(terms["scan_prior"].detach()) < 1e-8
