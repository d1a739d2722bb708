"""TrainedRun: the layout, the config and canonical space saved with the run, and old runs."""

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from scanimate.animate.avatar import Avatar
from scanimate.config import from_yaml, load_config, to_yaml
from scanimate.errors import InputError
from scanimate.models.canonical import CanonicalSpace
from scanimate.models.trained_run import TrainedRun

OLD_RUN = Path(__file__).resolve().parents[1] / "fixtures" / "run_v0_1"


def test_a_run_written_before_trained_run_poses_the_same_avatar(body_subject, tmp_path):
    run_dir = tmp_path / "old"
    shutil.copytree(OLD_RUN, run_dir)
    expected = np.load(run_dir / "expected_pose.npz")
    # the expected mesh was extracted in float32 (bf16 on the grid may move a sign change)
    avatar = Avatar(run_dir, subject_dir=body_subject, precision="float32")
    assert not (run_dir / "canonical.json").exists()  # opening a run writes nothing
    # g^c keeps the box its checkpoint was trained with (the body's box grown by 20 %), not
    # the 15 % canonical box a new run would give it
    body_box = avatar.subject.canonical_body(avatar.space.pose)
    lo, hi = body_box.amin(0), body_box.amax(0)
    assert torch.allclose(avatar.forward_net.box[0], lo - 0.2 * (hi - lo), atol=1e-5)
    assert np.allclose(avatar.geometry.box.numpy(), avatar.space.box, atol=1e-5)
    posed = avatar.pose_mesh(expected["pose"], expected["transl"], resolution=40, coarse=16)
    assert np.array_equal(posed.faces, expected["faces"])
    assert np.abs(posed.vertices - expected["vertices"]).max() < 1e-5
    assert np.abs(posed.colors - expected["colors"]).max() < 1e-5


def test_create_refuses_an_existing_run_and_force_starts_over(tmp_path):
    cfg = load_config("fast")
    run = TrainedRun.create(tmp_path / "r", cfg)
    (run.root / "marker").write_text("x")
    with pytest.raises(InputError, match="--resume"):
        TrainedRun.create(tmp_path / "r", cfg)
    TrainedRun.create(tmp_path / "r", cfg, resume=True)
    assert (run.root / "marker").is_file()
    TrainedRun.create(tmp_path / "r", cfg, force=True)
    assert not (run.root / "marker").exists()
    assert TrainedRun.open(tmp_path / "r").cfg == cfg
    with pytest.raises(InputError, match="config.yaml"):
        TrainedRun.open(tmp_path / "nothing")


def test_the_canonical_space_is_read_back_from_the_run_not_the_config(body_subject, tmp_path):
    cfg = load_config("fast")
    run = TrainedRun.create(tmp_path / "r", cfg)
    run.subject_dir = body_subject
    subject = run.subject(all_frames=False)
    space = run.canonical_space(subject)
    assert space.pose[3 * 1 + 2] == pytest.approx(np.deg2rad(25.0))  # left hip
    run.save_canonical_space(space)
    # a later change of the defaults does not move a trained run's canonical space
    cfg.canonical.hip_degrees, cfg.canonical.box_margin = 10.0, 0.5
    again = TrainedRun(run.root, cfg, body_subject).canonical_space(subject)
    assert np.array_equal(again.pose, space.pose) and np.array_equal(again.box, space.box)
    fresh = TrainedRun(tmp_path / "other", cfg, body_subject).canonical_space(subject)
    assert fresh.pose[5] == pytest.approx(np.deg2rad(10.0))
    assert (fresh.box[1] - fresh.box[0] > space.box[1] - space.box[0]).all()


def test_canonical_space_file_is_checked(tmp_path):
    (tmp_path / "c.json").write_text('{"pose": [0, 1], "box": [[0, 0, 0], [1, 1, 1]]}')
    with pytest.raises(InputError, match="72"):
        CanonicalSpace.load(tmp_path / "c.json")
    (tmp_path / "c.json").write_text("{")
    with pytest.raises(InputError, match="unreadable"):
        CanonicalSpace.load(tmp_path / "c.json")


def test_models_built_by_the_run_share_its_canonical_box(body_subject, tmp_path):
    cfg = load_config("fast", ["skinning.net.widths=[8,8,8]", "geometry.net.widths=[8,8,8,8]",
                               "geometry.net.skip_layer=2", "geometry.prior=none"])
    run = TrainedRun(tmp_path, cfg, body_subject)
    subject = run.subject(all_frames=False)
    space = run.canonical_space(subject)
    skin = run.build_skinning(subject, space, 3)
    geo = run.build_geometry(subject, space)
    box = torch.as_tensor(space.box, dtype=torch.float32)
    assert torch.equal(skin.forward_net.box, box) and torch.equal(geo.box, box)
    # a checkpoint of another shape is a one-line input error, not a traceback
    run.save("skinning", {"model": skin.state_dict(), "num_scans": 3})
    cfg.skinning.net.widths = (16, 16, 16)
    with pytest.raises(InputError, match="net sizes differ"):
        run.load_skinning(subject, space)


def test_legacy_keys_of_old_configs_are_dropped():
    text = (OLD_RUN / "config.yaml").read_text()
    assert "forward_box_margin" in text and "preset" in text
    cfg = from_yaml(text)
    assert "forward_box_margin" not in to_yaml(cfg) and "preset:" not in to_yaml(cfg)


def test_the_diffused_prior_setting_is_saved_with_the_run_and_old_runs_read_nearest(
        body_subject, tmp_path):
    from scanimate.body.weight_field import diffused_weight_grid

    overrides = ["skinning.net.prior_field=diffused", "skinning.net.prior_cell=0.06",
                 "skinning.net.prior_diffusion_margin=0.02",
                 "skinning.net.prior_diffusion_iterations=30", "skinning.net.prior_posed_steps=3"]
    cfg = load_config("fast", overrides)
    net = cfg.skinning.net
    assert (net.prior_field, net.prior_diffusion_margin, net.prior_diffusion_iterations,
            net.prior_posed_steps) == ("diffused", 0.02, 30, 3)
    run = TrainedRun.create(tmp_path / "r", cfg)
    assert "prior_field: diffused" in run.config_path.read_text()
    back = TrainedRun.open(run.root, subject_dir=body_subject)
    assert back.cfg == cfg
    subject = back.subject(all_frames=False)
    space = back.canonical_space(subject)
    model = back.build_skinning(subject, space, 1)
    assert model.prior_field == "diffused" and model.prior_posed_steps == 3
    box = torch.as_tensor(space.box, dtype=torch.float32)
    expected = diffused_weight_grid(subject.canonical_body(space.pose),
                                    subject.body.tensor("weights"), box, 0.06, 8, 0.02, 30)
    assert torch.equal(model.forward_net.prior_grid, expected)
    # runs written before the setting existed, and the defaults, read the nearest field
    old = from_yaml((OLD_RUN / "config.yaml").read_text())
    assert old.skinning.net.prior_field == "nearest"
    assert load_config("fast").skinning.net.prior_field == "nearest"
