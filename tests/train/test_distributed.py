"""Two processes (gloo, CPU) give the same losses and weights as one process with the same
global batch of frames."""

import datetime
import os
import socket

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from scanimate.config import load_config
from scanimate.train.skinning import train_stage
from tests.runs import skinning_setup

OVERRIDES = ["skinning.net.widths=[32,32,32]", "skinning.scan_points=300",
             "skinning.body_points=300", "skinning.smooth_triangles=100",
             "skinning.batch_frames=4", "skinning.pretrain.epochs=3", "skinning.joint.epochs=2",
             # the paper's nets: the fast preset's prior nets start at their priors, where
             # g^s's gradients are near zero and Adam's normalised steps amplify float noise
             # (sums of gradients in another order) to 2e-4 relative in the weights
             "skinning.net.forward_prior=none", "skinning.net.inverse_prior=none"]


def _train(subject_dir):
    torch.manual_seed(0)
    cfg = load_config("fast", OVERRIDES)
    run, subject, space, scans = skinning_setup(subject_dir, cfg)
    model = run.build_skinning(subject, space, len(scans))
    out = {}
    for stage in ("pretrain", "joint"):
        out[stage] = train_stage(model, scans, stage, cfg.skinning, seed=0)
    out["params"] = {n: float(p.detach().double().abs().sum()) for n, p in
                     model.named_parameters()}
    return out


def _worker(rank, size, port, subject_dir, queue):
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    dist.init_process_group("gloo", rank=rank, world_size=size,
                            timeout=datetime.timedelta(seconds=120))
    torch.set_num_threads(1)
    try:
        out = _train(subject_dir)
        if rank == 0:
            queue.put(out)
    finally:
        dist.destroy_process_group()


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_match_one(body_subject):
    single = _train(body_subject)
    ctx = mp.get_context("spawn")
    queue = ctx.SimpleQueue()
    mp.start_processes(_worker, args=(2, _free_port(), body_subject, queue), nprocs=2,
                       start_method="spawn")
    multi = queue.get()
    for stage in ("pretrain", "joint"):
        for key in ("total", "body", "scan_prior"):
            assert multi[stage][key] == pytest.approx(single[stage][key], rel=1e-4), (stage, key)
    for name, value in single["params"].items():
        assert multi["params"][name] == pytest.approx(value, rel=1e-4), name
