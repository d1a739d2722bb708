"""Uneven shares across ranks: 3 processes (gloo, CPU) over a 6-frame subject, with batches
of 4 frames (shares 2/1/1, then a short last batch of 2: shares 1/1/0) and of 2 frames (one
rank empty at every step), give the losses and weights of one process with the same global
batch; and the per-term algebra behind it (each rank's terms weighted by n_rank / n_batch sum
to the batch's terms and gradients), checked in one process."""

import datetime
import os
import pickle
import socket

import numpy as np
import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from scanimate.config import load_config
from scanimate.train import distributed as D
from scanimate.train.geometry import (
    canonical_samples,
    geometry_losses,
    make_geometry_batch,
    train_geometry,
)
from scanimate.train.run import body_samples
from scanimate.train.skinning import loss_terms, make_batch, share_smoothness, train_stage
from scanimate.train.texture import train_texture
from tests.runs import skinning_setup

RANKS = 3
OVERRIDES = ["skinning.net.widths=[32,32,32]", "skinning.scan_points=200",
             "skinning.body_points=200", "skinning.smooth_triangles=100",
             "skinning.pretrain.epochs=3", "skinning.joint.epochs=2",
             # the paper's nets (see test_distributed.py: at the fast preset's priors Adam
             # amplifies float noise)
             "skinning.net.forward_prior=none", "skinning.net.inverse_prior=none",
             "geometry.prior=none", "geometry.net.widths=[32,32,32]", "geometry.net.skip_layer=2",
             "geometry.iterations=5", "geometry.batch_frames=4", "geometry.surface_points=200",
             "geometry.box_points=100", "geometry.perturbed_points=200",
             "texture.widths=[32,32]", "texture.skip_layer=1", "texture.iterations=5",
             "texture.batch_frames=4", "texture.surface_points=200"]
SKINNING_CASES = (4, 2)  # batch_frames over 6 frames: shares 2/1/1 + 1/1/0, and 1/1/0


def _canonical(scans):
    """Stand-ins for the canonical scans (the posed ones, every triangle kept): enough to
    exercise the geometry and texture loops."""
    return [canonical_samples(s.vertices, s.faces, torch.ones(len(s.faces), dtype=torch.bool),
                              s.pose, s.colors) for s in scans]


def _record(history):
    return lambda it, total, values: history.append(dict(values))


def _params(module):
    return {n: p.detach().double().numpy().copy() for n, p in module.named_parameters()}


def _train_all(subject_dir):
    """Every case's per-step logged values and final parameters (numpy, so they pickle by
    value)."""
    out = {}
    for batch_frames in SKINNING_CASES:
        cfg = load_config("fast", OVERRIDES + [f"skinning.batch_frames={batch_frames}"])
        torch.manual_seed(0)
        run, subject, space, scans = skinning_setup(subject_dir, cfg)
        model = run.build_skinning(subject, space, len(scans))
        history = []
        for stage in ("pretrain", "joint"):
            train_stage(model, scans, stage, cfg.skinning, seed=0, on_step=_record(history))
        out[f"skinning/{batch_frames}"] = {"history": history, "params": _params(model)}
    canon = _canonical(scans)
    torch.manual_seed(1)
    geometry = run.build_geometry(subject, space)
    history = []
    train_geometry(geometry, model.forward_net, canon, body_samples(subject, space),
                   cfg.geometry, seed=0, on_step=_record(history))
    out["geometry"] = {"history": history, "params": _params(geometry.sdf_net)}
    torch.manual_seed(2)
    texture = run.build_texture(geometry)
    history = []
    train_texture(texture, geometry, model.forward_net, canon, cfg.texture, seed=0,
                  on_step=_record(history))
    out["texture"] = {"history": history, "params": _params(texture.color_net)}
    return out


def _worker(rank, size, port, subject_dir, out_dir):
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=size,
                            timeout=datetime.timedelta(seconds=120))
    try:
        result = _train_all(subject_dir)
    finally:
        dist.destroy_process_group()
    # a file, not a queue: a pipe holds 64 kB, and the parent reads only after the join
    with open(out_dir / f"rank{rank}.pkl", "wb") as f:
        pickle.dump(result, f)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def runs(body_subject, tmp_path_factory):
    """(single process, {rank: 3-process results})."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        single = _train_all(body_subject)
    finally:
        torch.set_num_threads(threads)
    out_dir = tmp_path_factory.mktemp("ranks")
    mp.start_processes(_worker, args=(RANKS, _free_port(), body_subject, out_dir),
                       nprocs=RANKS, start_method="spawn")
    multi = {}
    for rank in range(RANKS):
        with open(out_dir / f"rank{rank}.pkl", "rb") as f:
            multi[rank] = pickle.load(f)
    return single, multi


# Tolerances. The ranks sum the same per-frame gradients in another order than one process
# (weighted partial means of 2/1/1 frames instead of one mean over the batch): float32 noise
# of ~1e-7 relative per step, which Adam's normalised steps amplify where a gradient is near
# zero (most in the first steps, and at the texture stage's 10x rate). Observed worst cases:
# parameters 7e-5 of their tensor's largest |value| (texture; skinning 4e-6), logged values
# 3e-6 relative (geometry; skinning 2e-7). Weighting by 1 / world size instead is off by
# 6e-2 .. 1.1 in the parameters and 0.34 .. 0.45 in the logs; leaving out the E_Sm
# correction (share_smoothness) by 1.2e-3 in the skinning logs.
PARAM_TOL = 1e-3  # of the largest |value| of the parameter tensor
LOG_TOL = 1e-4  # relative


@pytest.mark.parametrize("case", [f"skinning/{b}" for b in SKINNING_CASES]
                         + ["geometry", "texture"])
def test_three_uneven_ranks_match_one_process(runs, case):
    single, multi = runs
    ref = single[case]
    # every rank holds the same weights and logs the same values, bit for bit
    for rank in range(1, RANKS):
        assert multi[rank][case]["history"] == multi[0][case]["history"], rank
        for name, value in multi[0][case]["params"].items():
            assert np.array_equal(multi[rank][case]["params"][name], value), (rank, name)
    got = multi[0][case]
    assert len(got["history"]) == len(ref["history"])
    for step, (a, b) in enumerate(zip(got["history"], ref["history"], strict=True)):
        assert a.keys() == b.keys(), step
        for key in b:
            assert a[key] == pytest.approx(b[key], rel=LOG_TOL, abs=1e-9), (step, key)
    for name, value in ref["params"].items():
        scale = np.abs(value).max()
        assert np.abs(got["params"][name] - value).max() <= PARAM_TOL * scale, name


def _grads(module, value):
    module.zero_grad(set_to_none=True)
    value.backward(retain_graph=True)
    return {n: p.grad.clone() for n, p in module.named_parameters() if p.grad is not None}


def _assert_close(a, b, what):
    assert a.keys() == b.keys(), what
    for n in b:
        scale = b[n].abs().max().clamp_min(1e-12)
        assert (a[n] - b[n]).abs().max() <= 1e-5 * scale, (what, n)


def _shares(rows, size=RANKS):
    return [D.Share(D.shard(rows, r, size), len(rows), size) for r in range(size)]


def test_share_weighting_gives_the_batch_terms_and_gradients(body_subject):
    """Skinning, joint stage (every term, E_Sm with concave exclusion): for shares 2/1/1 of a
    4-frame batch, sum over ranks of n_rank / n_batch times each rank's term (after
    share_smoothness) equals the batch's term, in value and gradient; without the E_Sm
    correction, or weighting by 1 / world size, it does not."""
    cfg = load_config("fast", OVERRIDES)
    torch.manual_seed(0)
    run, subject, space, scans = skinning_setup(body_subject, cfg)
    model = run.build_skinning(subject, space, len(scans))
    rows = np.array([4, 1, 5, 2])
    full_batch = make_batch([scans[r] for r in rows], model, cfg.skinning, 0, 7)
    full = loss_terms(model, full_batch, "joint", cfg.skinning)
    assert {"body", "scan_prior", "sparsity", "latent", "weight_cycle", "position_cycle",
            "smoothness"} <= full.keys()
    parts = []
    for share in _shares(rows):
        batch = make_batch([scans[r] for r in share.rows], model, cfg.skinning, 0, 7)
        parts.append((share, batch, loss_terms(model, batch, "joint", cfg.skinning)))
    kept_total = sum(b.keep.sum() for _, b, _ in parts).double()
    assert kept_total < full_batch.keep.numel()  # some triangles are left out (concave)
    kept_frac = [float(b.keep.sum() / kept_total) for _, b, _ in parts]
    assert not np.allclose(kept_frac, [s.weight for s, _, _ in parts])  # uneven per frame
    for name in full:
        want = _grads(model, full[name])
        value, grads = 0.0, {}
        for share, batch, terms in parts:
            term = share_smoothness(terms, batch.keep, share.weight, kept_total)[name]
            value = value + share.weight * term
            for n, g in _grads(model, share.weight * term).items():
                grads[n] = grads.get(n, 0) + g
        assert value.item() == pytest.approx(full[name].item(), rel=1e-5), name
        _assert_close(grads, want, name)
    # the controls: E_Sm without its correction, and any frame term at 1 / world size
    plain = sum(s.weight * t["smoothness"] for s, _, t in parts)
    assert plain.item() != pytest.approx(full["smoothness"].item(), rel=1e-3)
    even = sum(t["scan_prior"] / RANKS for _, _, t in parts)
    assert even.item() != pytest.approx(full["scan_prior"].item(), rel=1e-3)


def test_share_weighting_gives_the_batch_geometry_terms(body_subject):
    cfg = load_config("fast", OVERRIDES)
    torch.manual_seed(0)
    run, subject, space, scans = skinning_setup(body_subject, cfg)
    skin = run.build_skinning(subject, space, len(scans))
    canon = _canonical(scans)
    body = body_samples(subject, space)
    torch.manual_seed(1)
    geometry = run.build_geometry(subject, space)
    box = geometry.box.cpu()
    rows = np.array([3, 0, 5, 1])

    def terms_of(r):
        batch = make_geometry_batch(canon, body, box, cfg.geometry, 0, 3, r)
        return geometry_losses(geometry, skin.forward_net, *batch)

    full = terms_of(rows)
    parts = [(s, terms_of(s.rows)) for s in _shares(rows)]
    for name in full:
        want = _grads(geometry.sdf_net, full[name])
        value, grads = 0.0, {}
        for share, terms in parts:
            value = value + share.weight * terms[name]
            for n, g in _grads(geometry.sdf_net, share.weight * terms[name]).items():
                grads[n] = grads.get(n, 0) + g
        assert value.item() == pytest.approx(full[name].item(), rel=1e-5), name
        _assert_close(grads, want, name)


def test_shares_and_their_weights():
    rows = np.arange(4)
    shares = _shares(rows)
    assert [list(s.rows) for s in shares] == [[0, 3], [1], [2]]
    assert [s.weight for s in shares] == [0.5, 0.25, 0.25]
    assert not any(s.some_empty for s in shares)
    short = _shares(rows[:2])
    assert [s.empty for s in short] == [False, False, True]
    assert [s.weight for s in short] == [0.5, 0.5, 0.0]
    assert all(s.some_empty for s in short)
    # one process: the whole batch, weight 1, and the helpers do nothing
    assert D.share_of(rows).weight == 1.0 and list(D.share_of(rows).rows) == [0, 1, 2, 3]
    assert D.collective_device() == torch.device("cpu")
    t = torch.tensor(2.5)
    assert D.sum_across(t) is t
    assert D.average_scalars({"a": torch.tensor(0.25), "b": 2}) == {"a": 0.25, "b": 2.0}


class _Stop(Exception):
    pass


def test_every_collective_takes_the_groups_device(monkeypatch):
    """Under nccl the collectives get CUDA tensors (no GPU here: the group's device is faked
    as "meta" and the collectives record what they are given)."""
    monkeypatch.setattr(D, "world", lambda: (1, RANKS))
    monkeypatch.setattr(D.dist, "get_backend", lambda group=None: "nccl")
    monkeypatch.setattr(D.torch.cuda, "current_device", lambda: 0)
    assert D.collective_device() == torch.device("cuda", 0)
    meta = torch.device("meta")
    monkeypatch.setattr(D, "collective_device", lambda: meta)
    seen = []

    def all_reduce(t, op=None, group=None):
        seen.append(t.device)
        raise _Stop

    def broadcast_object_list(objects, src=None, group=None, device=None):
        seen.append(device)
        raise _Stop

    monkeypatch.setattr(D.dist, "all_reduce", all_reduce)
    monkeypatch.setattr(D.dist, "broadcast_object_list", broadcast_object_list)
    net = torch.nn.Linear(3, 2)
    net(torch.ones(1, 3)).sum().backward()
    calls = [lambda: D.average_gradients(net, 0.5),
             lambda: D.average_gradients(torch.nn.Linear(2, 2)),  # no gradients: zeros
             lambda: D.average_scalars({"a": torch.tensor(1.0), "b": 2.0}, 0.25),
             lambda: D.average_scalars(None, 0.0, ["a", "b"]),
             lambda: D.sum_across(torch.tensor(3.0)),
             lambda: D.broadcast_names(None)]
    for call in calls:
        with pytest.raises(_Stop):
            call()
    assert seen == [meta] * len(calls)
