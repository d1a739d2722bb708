"""Mesh extraction cost: dense vs coarse-to-fine marching cubes on an analytic torus.

    python scripts/bench_extract.py --out out/bench/extract.json [--net] [--run RUN_DIR]

For each resolution (128, 256) prints the SDF evaluations, wall seconds (median of ``--repeat``
runs) and the symmetric vertex Hausdorff distance between the two meshes, in voxels. ``--net``
adds an SDF network (the geometric-init sphere of a 256 x 4 SDFNet, the size of a CPU preset),
where the evaluations dominate: dense at 128 and coarse-to-fine at 128 and 256. ``--run`` adds
a trained avatar in a frame of the shipped CMU walk: dense and coarse-to-fine on the avatar's
grid (about 128^3 and 256^3 cubic cells, the same SDF; Hausdorff in the longest cell side), and
the whole animated frame (extraction + projection + skinning + colour) per resolution.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from pykdtree.kdtree import KDTree

from scanimate.mesh.extract import cubic_cells, extract_mesh, extract_mesh_dense

BOX = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])


def torus(points: np.ndarray, major: float = 0.5, minor: float = 0.2) -> np.ndarray:
    ring = np.linalg.norm(points[:, [0, 2]], axis=1) - major
    return np.hypot(ring, points[:, 1]) - minor


def hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    d_ab, _ = KDTree(b).query(a)
    d_ba, _ = KDTree(a).query(b)
    return float(max(d_ab.max(), d_ba.max()))


def run(extract, fn, resolution: int, repeat: int, **kwargs) -> tuple[dict, np.ndarray]:
    seconds = []
    for _ in range(repeat):
        vertices, faces, stats = extract(fn, BOX, resolution=resolution, **kwargs)
        seconds.append(stats.seconds)
    row = {
        "evaluations": stats.evaluations,
        "fraction_of_dense": stats.fraction,
        "seconds": statistics.median(seconds),
        "vertices": len(vertices),
        "faces": len(faces),
        "evaluations_per_level": stats.evaluations_per_level,
    }
    return row, vertices


def bench_torus(repeat: int, coarse: int) -> dict:
    results = {}
    for res in (128, 256):
        dense, vd = run(extract_mesh_dense, torus, res, repeat)
        c2f, vc = run(extract_mesh, torus, res, repeat, coarse=coarse)
        c2f["hausdorff_voxels"] = hausdorff(vc, vd) / (2.0 / res)
        results[str(res)] = {"dense": dense, "coarse_to_fine": c2f}
    return results


def bench_net(coarse: int) -> dict:
    from scanimate.nets.sdf import SDFNet, SDFNetConfig

    torch.manual_seed(0)
    cfg = SDFNetConfig(widths=(256, 256, 256, 256), skip_layer=2, init_radius=0.6)
    net = SDFNet(cfg).eval()

    def fn(points: torch.Tensor) -> torch.Tensor:
        cond = torch.zeros(1, len(points), cfg.cond_dim)
        return net.sdf(points[None], cond)[0]

    results = {}
    dense, vd = run(extract_mesh_dense, fn, 128, 1, torch_input=True)
    c2f, vc = run(extract_mesh, fn, 128, 1, coarse=coarse, torch_input=True)
    c2f["hausdorff_voxels"] = hausdorff(vc, vd) / (2.0 / 128)
    results["128"] = {"dense": dense, "coarse_to_fine": c2f}
    c2f256, _ = run(extract_mesh, fn, 256, 1, coarse=coarse, torch_input=True)
    rate = dense["evaluations"] / dense["seconds"]
    estimate = {"evaluations": 257**3, "seconds_estimated": 257**3 / rate}
    results["256"] = {"dense": estimate, "coarse_to_fine": c2f256}
    results["points_per_second"] = rate
    return results


def bench_avatar(run_dir: Path, coarse: int, frame: int = 10) -> dict:
    from scanimate.animate.avatar import Avatar
    from scanimate.data.motion import builtin_motion_path, load_motion

    avatar = Avatar(run_dir)
    motion = load_motion(builtin_motion_path("cmu_01_01"), avatar.subject.body)
    pose, transl = motion.poses[frame], motion.trans[frame]
    fn = avatar.sdf_function(pose)
    box = avatar.box
    results = {}
    for res in (128, 256):
        # the avatar's grid: about res^3 cubic cells over its canonical box
        cells, coarse_cells = cubic_cells(box, res, coarse)
        voxel = float(((box[1] - box[0]) / np.asarray(cells)).max())
        dense_v, _, dense = extract_mesh_dense(fn, box, resolution=cells, torch_input=True)
        c2f_v, _, c2f = extract_mesh(fn, box, resolution=cells, coarse=coarse_cells,
                                     torch_input=True)
        t0 = time.perf_counter()
        avatar.pose_mesh(pose, transl, resolution=res, coarse=coarse)
        frame_seconds = time.perf_counter() - t0
        rows = {}
        for name, stats, verts in (("dense", dense, dense_v), ("coarse_to_fine", c2f, c2f_v)):
            rows[name] = {"evaluations": stats.evaluations, "fraction_of_dense": stats.fraction,
                          "seconds": stats.seconds, "vertices": len(verts),
                          "cells": list(cells)}
        rows["coarse_to_fine"]["hausdorff_voxels"] = hausdorff(c2f_v, dense_v) / voxel
        rows["coarse_to_fine"]["animated_frame_seconds"] = frame_seconds
        results[str(res)] = rows
    return results


def print_table(name: str, results: dict) -> None:
    print(f"\n{name}")
    print("| res | method | evaluations | % of dense | seconds | Hausdorff (voxels) |")
    print("|---|---|---|---|---|---|")
    for res, rows in results.items():
        if not isinstance(rows, dict):
            continue
        for method, row in rows.items():
            seconds = row.get("seconds", row.get("seconds_estimated"))
            est = "" if "seconds" in row else " (est.)"
            frac = row.get("fraction_of_dense", 1.0) * 100
            hd = row.get("hausdorff_voxels", "")
            hd = f"{hd:.3f}" if hd != "" else ""
            print(
                f"| {res} | {method} | {row['evaluations']:,} | {frac:.2f} | "
                f"{seconds:.2f}{est} | {hd} |"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench/extract.json"))
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--coarse", type=int, default=32)
    parser.add_argument("--net", action="store_true", help="also time an SDF network")
    parser.add_argument("--run", type=Path, default=None, help="also time a trained avatar")
    args = parser.parse_args()
    t0 = time.perf_counter()
    report = {
        "torch_threads": torch.get_num_threads(),
        "coarse": args.coarse,
        "torus": bench_torus(args.repeat, args.coarse),
    }
    print_table("torus (R = 0.5, r = 0.2, box [-1, 1]^3)", report["torus"])
    if args.net:
        report["sdf_net_256x4"] = bench_net(args.coarse)
        print_table("SDFNet 256 x 4 (init sphere)", report["sdf_net_256x4"])
        print(f"network: {report['sdf_net_256x4']['points_per_second']:,.0f} points/s")
    if args.run is not None:
        report["avatar"] = bench_avatar(args.run, args.coarse)
        print_table(f"avatar {args.run.name} (cmu_01_01 frame 10)", report["avatar"])
        for res, rows in report["avatar"].items():
            print(f"animated frame at {res}^3 (extract + skin + colour): "
                  f"{rows['coarse_to_fine']['animated_frame_seconds']:.2f} s")
    report["total_seconds"] = time.perf_counter() - t0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(f"\nwrote {args.out} ({report['total_seconds']:.1f} s)")


if __name__ == "__main__":
    main()
