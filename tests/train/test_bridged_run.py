"""A fast-preset run on a subject whose cloth hangs between the legs: the preset's settings
for such cloth (straight legs, the leg-mixed weights, the global pose encoding, the
near-surface distances, the recent motion) are used in training and come back when the run is
loaded for inference."""

from __future__ import annotations

import json

import numpy as np
import torch

from scanimate.cli import main
from tests.models.test_canonical import _subject
from tests.test_bench_scripts import TINY

SHORT = [*TINY, "skinning.pretrain.epochs=1", "skinning.joint.epochs=1",
         "geometry.iterations=3", "geometry.bridged_iterations=4",
         "geometry.near_surface_points=50"]


def test_a_skirt_run_trains_and_loads_with_the_bridged_settings(tmp_path):
    from scanimate.animate.avatar import Avatar
    from scanimate.body.weight_field import legs_weight_grid
    from scanimate.nets.pose_encoding import GlobalPoseEncoding

    subject = _subject(tmp_path / "subject", skirt=True)
    run = tmp_path / "run"
    assert main(["train", str(subject), "--out", str(run), "--preset", "fast", "--quiet",
                 "--stages", "skinning,geometry", *SHORT]) == 0
    assert json.loads((run / "canonical.json").read_text())["bridged"] is True
    # the near-surface term took part in the surface's training (a skirt: bridged)
    losses = json.loads((run / "geometry.json").read_text())["losses"]
    assert losses["near_surface"] > 0
    avatar = Avatar(run)
    assert isinstance(avatar.geometry.pose_encoding, GlobalPoseEncoding)
    # the surface sees the recent motion (the preset's lags for such cloth alone): the
    # checkpoint loaded into a surface built with the motion inputs
    assert avatar.motion_lags == (0.2, 0.4)
    assert avatar.run.cfg.geometry.motion_lags == ()
    net = avatar.run.skinning_config(avatar.space)
    assert net.prior_field == "legs" and net.prior_diffusion_margin == net.prior_legs_margin
    expected = legs_weight_grid(avatar.subject.canonical_body(avatar.space.pose),
                                avatar.subject.body.tensor("weights"), avatar.forward_net.box,
                                net.prior_cell, net.prior_neighbours, net.prior_legs_margin)
    assert torch.equal(avatar.forward_net.prior_grid, expected)
    posed = avatar.pose_mesh(np.zeros(72), np.zeros(3), resolution=32)
    assert len(posed.faces) > 0
