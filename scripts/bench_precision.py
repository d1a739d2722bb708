"""How far bfloat16 (``precision=bf16``) or TF32 (``precision=tf32``, CUDA only) matrix
products move what training computes.

    python scripts/bench_precision.py [--run RUN] [--points 20000] [--precision bf16|tf32]
        [--device cpu|cuda] [--json out/bench/precision.json]

The nets are evaluated twice on the same inputs, once in float32 and once under
``scanimate.nets.mlp.matmul_precision`` of the chosen precision (what the ``precision`` key
does in training), and the differences are printed:

- the SDF net (the paper's sizes, or the trained run's net with ``--run``): the signed distance
  (mean and max absolute error, in the net's normalised units and in mm of a 1 m half box), the
  spatial gradient that the eikonal and normal terms read (mean relative error and mean angle),
  the eikonal term itself, and the weight gradients of the eikonal + normal loss (relative
  error of their norm, cosine to float32's);
- the skinning nets (forward g^c on canonical points; paper sizes, or the run's): the mean
  absolute error of the 24 weights.

Inputs: points uniform in [-1, 1]^3 (the normalised box) with random conditioning (paper sizes),
or the run's canonical box and zero pose features (``--run``). Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import torch

from bench_common import report


def _sdf_figures(net, x, cond, candidate) -> dict:
    from scanimate.nets.mlp import matmul_precision

    target = torch.nn.functional.normalize(torch.randn_like(x), dim=-1)

    def run(dtype):
        net.zero_grad(set_to_none=True)
        with matmul_precision(dtype):
            f, _, grad = net.value_and_gradient(x, cond)
            eikonal = ((grad.norm(dim=-1) - 1.0) ** 2).mean()
            loss = eikonal + (grad - target).norm(dim=-1).mean()
        loss.backward()
        weights = torch.cat([p.grad.flatten() for p in net.parameters() if p.grad is not None])
        return f.detach(), grad.detach(), float(eikonal.detach()), weights

    f32, g32, e32, w32 = run(None)
    f16, g16, e16, w16 = run(candidate)
    err = (f16 - f32).abs()
    cos = torch.nn.functional.cosine_similarity(g16, g32, dim=-1).clamp(-1, 1)
    return {
        "sdf_mean_abs": float(err.mean()), "sdf_max_abs": float(err.max()),
        "sdf_mean_abs_mm_per_m": float(err.mean()) * 1000.0,
        "grad_mean_rel": float(((g16 - g32).norm(dim=-1) / g32.norm(dim=-1)).mean()),
        "grad_mean_angle_deg": float(torch.rad2deg(torch.acos(cos)).mean()),
        "eikonal_f32": e32, "eikonal_candidate": e16,
        "weight_grad_norm_rel": float((w16.norm() - w32.norm()).abs() / w32.norm()),
        "weight_grad_cosine": float(torch.nn.functional.cosine_similarity(
            w16.double(), w32.double(), dim=0)),
    }


def _skinning_figures(forward_net, x, candidate) -> dict:
    from scanimate.nets.mlp import matmul_precision

    with torch.no_grad():
        w32 = forward_net(x)
        with matmul_precision(candidate):
            w16 = forward_net(x)
    return {"weights_mean_abs": float((w16 - w32).abs().mean()),
            "weights_max_abs": float((w16 - w32).abs().max())}


def bench(run_dir: Path | None, points: int, seed: int, log=print, precision: str = "bf16",
          device: str = "cpu") -> dict:
    from scanimate.config import load_config
    from scanimate.nets.sdf import SDFNet
    from scanimate.nets.skinning import ForwardSkinningNet
    from scanimate.utils.device import resolve_device, resolve_precision

    dev = resolve_device(device)
    candidate = resolve_precision(precision, dev)

    torch.manual_seed(seed)
    if run_dir is None:
        cfg = load_config("paper")
        sdf = SDFNet(cfg.geometry.net)
        with torch.no_grad():  # off the sphere initialisation: every weight in play
            for p in sdf.parameters():
                p.add_(0.002 * torch.randn_like(p))
        x = torch.rand(1, points, 3) * 2 - 1
        cond = torch.randn(1, points, sdf.cfg.cond_dim) if sdf.cfg.cond_dim else None
        box = torch.tensor([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
        forward_net = ForwardSkinningNet(box, replace(cfg.skinning.net, forward_prior="none"))
        canon = x
        source = "paper sizes, random weights"
    else:
        from scanimate.models.trained_run import TrainedRun

        run = TrainedRun.open(run_dir)
        subject = run.subject()
        space = run.canonical_space(subject)
        geometry = run.load_geometry(subject, space, torch.device("cpu"))
        skin, _ = run.load_skinning(subject, space, torch.device("cpu"))
        sdf, forward_net = geometry.sdf_net, skin.forward_net
        box = geometry.box
        canon = box[0] + torch.rand(1, points, 3) * (box[1] - box[0])
        x = geometry.normalize(canon)
        cond = geometry.condition(canon, torch.zeros(1, 23, 4), forward_net)
        source = f"trained run {run_dir.name}"
    sdf, forward_net = sdf.to(dev), forward_net.to(dev)
    x, canon = x.to(dev), canon.to(dev)
    cond = None if cond is None else cond.to(dev)
    log(f"comparing float32 and {precision} on {points} points ({source}, {dev}) ...")
    return {"source": source, "points": points, "precision": precision, "device": str(dev),
            "sdf": _sdf_figures(sdf, x, cond, candidate),
            "skinning": _skinning_figures(forward_net, canon, candidate)}


def format_table(result: dict) -> str:
    s, k = result["sdf"], result["skinning"]
    return "\n".join([
        f"{result['precision']} against float32, {result['points']} points, "
        f"{result['source']}, {result['device']}",
        f"SDF value        mean |err| {s['sdf_mean_abs']:.2e} (max {s['sdf_max_abs']:.2e}) "
        f"normalised units = {s['sdf_mean_abs_mm_per_m']:.3f} mm per m of half box",
        f"SDF gradient     mean relative error {s['grad_mean_rel']:.2e}, mean angle "
        f"{s['grad_mean_angle_deg']:.3f} deg",
        f"eikonal term     float32 {s['eikonal_f32']:.5f}, {result['precision']} "
        f"{s['eikonal_candidate']:.5f}",
        f"weight gradients norm relative error {s['weight_grad_norm_rel']:.2e}, cosine "
        f"{s['weight_grad_cosine']:.5f}",
        f"skinning g^c     mean |err| {k['weights_mean_abs']:.2e} (max "
        f"{k['weights_max_abs']:.2e}) of the 24 weights",
    ])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, default=None, help="a trained run (default: the "
                        "paper's sizes with random weights)")
    parser.add_argument("--points", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--precision", default="bf16", choices=("bf16", "tf32"),
                        help="the precision compared with float32 (tf32 differs only on CUDA)")
    parser.add_argument("--device", default="cpu", help="cpu, cuda[:N] or auto")
    parser.add_argument("--json", type=Path, default=None, help="write the result here")
    args = parser.parse_args(argv)
    if args.points < 1:
        parser.error("--points must be >= 1")
    if args.run is not None and not args.run.is_dir():
        parser.error(f"run directory not found: {args.run}")
    return report("bench_precision", lambda log: bench(args.run, args.points, args.seed, log,
                                                       args.precision, args.device),
                  format_table, args.json)


if __name__ == "__main__":
    sys.exit(main())
