"""The paper preset end to end: every stage (skinning pretrain and joint, geometry, texture)
trains two iterations with the paper's nets on the tiny body subject, fewer points only, and the
run then loads as an Avatar and poses."""

import numpy as np
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from scanimate.cli import main
from scanimate.config import SDFNetConfig, SkinningNetConfig, load_config
from scanimate.models.trained_run import TrainedRun
from scanimate.nets.sdf import SDFNet

# 6 frames in batches of 4: one epoch is 2 iterations
FEWER_POINTS = ["device=cpu", "log_every=1", "skinning.pretrain.epochs=1",
                "skinning.joint.epochs=1", "skinning.scan_points=200", "skinning.body_points=200",
                "skinning.smooth_triangles=50", "geometry.iterations=2",
                "geometry.surface_points=200", "geometry.box_points=100",
                "geometry.perturbed_points=200", "texture.iterations=2",
                "texture.surface_points=200"]


@pytest.fixture(scope="module")
def paper_run(body_subject, tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "run"
    assert main(["train", str(body_subject), "--out", str(out), "--preset", "paper", "--quiet",
                 *FEWER_POINTS]) == 0
    return out


def test_the_paper_preset_keeps_the_papers_nets():
    cfg = load_config("paper", FEWER_POINTS)
    assert cfg.skinning.net == SkinningNetConfig()
    assert cfg.skinning.net.widths == (256, 256, 256)
    assert cfg.skinning.net.forward_prior == cfg.skinning.net.inverse_prior == "none"
    assert cfg.geometry.net == SDFNetConfig() and cfg.geometry.prior == "none"
    assert cfg.geometry.pose_encoding == "local"
    assert cfg.texture.widths == (512, 512, 512, 343, 512, 512)


def test_every_stage_ran_two_iterations(paper_run):
    acc = EventAccumulator(str(paper_run / "logs"), size_guidance={"scalars": 0})
    acc.Reload()
    for tag in ("skinning/pretrain/total", "skinning/joint/total", "geometry/total",
                "texture/color_l1"):
        steps = [e.step for e in acc.Scalars(tag)]
        assert steps == [1, 2], tag
        assert all(np.isfinite(e.value) for e in acc.Scalars(tag))
    tags = set(acc.Tags()["scalars"])
    assert "skinning/joint/weight_cycle" in tags and "skinning/joint/smoothness" in tags
    assert "skinning/pretrain/weight_cycle" not in tags  # lambda_C' = 0 in stage 1
    run = TrainedRun.open(paper_run)
    assert all(run.stage_complete(s) for s in ("skinning", "geometry", "texture"))


def test_the_paper_run_loads_as_an_avatar_and_poses(paper_run, body_subject):
    from scanimate.animate.avatar import Avatar

    avatar = Avatar(paper_run)
    # the nets it loaded are the paper's: same tensors as freshly built default nets
    fresh = SDFNet(SDFNetConfig())
    assert {k: v.shape for k, v in avatar.geometry.sdf_net.state_dict().items()} == {
        k: v.shape for k, v in fresh.state_dict().items()}
    widths = [m.out_features for m in avatar.forward_net.mlp.layers]
    assert widths == [256, 256, 256, 24]
    assert avatar.texture is not None
    frame = avatar.subject.frames[0]
    posed = avatar.pose_mesh(frame.pose, frame.transl, resolution=32, coarse=16)
    assert len(posed.faces) > 100 and np.isfinite(posed.vertices).all()
    assert posed.colors is not None and posed.colors.shape == posed.vertices.shape
    # two iterations leave f near its initial sphere (the inscribed one, radius 1 in
    # normalised units): the mesh sits inside the canonical box, round its centre
    box = avatar.box
    centre = 0.5 * (box[0] + box[1])
    r = np.linalg.norm(posed.canonical_vertices - centre, axis=1) / float(avatar.geometry.scale)
    assert 0.4 < np.median(r) < 1.4
    # posed: root rotation and translation re-applied around the canonical mesh
    world_centre = avatar.skin(centre[None], frame.pose, frame.transl)[0]
    assert np.linalg.norm(posed.vertices.mean(0) - world_centre) < 0.5 * float(
        avatar.geometry.scale)
