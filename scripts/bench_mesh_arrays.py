"""Bytes and seconds of a subject's scans in each mesh file form, and the subject's disk.

    python scripts/bench_mesh_arrays.py --subject out/demo/subject [--scans 8] \\
        [--levels 1,4,6] [--json out/bench/mesh_arrays.json]

For ``--scans`` of the subject's scans (evenly picked), each is written and read back, timed,
as: float32 binary PLY; the compact arrays (``scanimate.data.meshio.ARRAYS_SUFFIX``) with the
faces as the file has them, at each zlib ``--levels`` (0: numpy's default); and the compact
arrays with the faces sorted (:func:`scanimate.mesh.topology.sort_faces`), at each level. A
compact file must read back to the PLY's float32 positions and the same faces, or the bench
stops with an error. Also the subject's bytes per top-level entry (``frames/``, ``gt/``, ...).
Prints a table and writes JSON::

    {"subject", "scans", "vertices_mean", "faces_mean",
     "forms": {"<form>": {"bytes_mean", "ratio_to_ply", "write_s_mean", "read_s_mean"}},
     "subject_mb": {"total": ..., "frames": ..., "gt": ..., ...}}
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench_common import report


def _disk_mb(path: Path) -> float:
    """Bytes of the files under ``path`` (hard links counted once), in MB (10^6)."""
    seen, total = set(), 0
    for p in [path] if path.is_file() else path.rglob("*"):
        if p.is_file():
            st = p.stat()
            if (st.st_dev, st.st_ino) not in seen:
                seen.add((st.st_dev, st.st_ino))
                total += st.st_size
    return total / 1e6


def bench(subject: Path, scans: int, levels: list[int], log=print) -> dict:
    """Write and read ``scans`` of the subject's scans in every form (see the module
    docstring); the JSON result."""
    from scanimate.data.dataset import SubjectDataset
    from scanimate.data.meshio import Mesh, read_mesh, write_mesh
    from scanimate.errors import InputError
    from scanimate.mesh.topology import sort_faces

    dataset = SubjectDataset(subject)
    ids = [dataset.all_ids[k] for k in
           sorted({int(round(x)) for x in np.linspace(0, len(dataset.all_ids) - 1, scans)})]
    forms: dict[str, dict[str, list[float]]] = {}
    sizes = {"vertices": [], "faces": []}

    def timed(form: str, path: Path, mesh: Mesh, write) -> Mesh:
        start = time.perf_counter()
        write(path, mesh)
        wrote = time.perf_counter() - start
        start = time.perf_counter()
        back = read_mesh(path)
        row = forms.setdefault(form, {"bytes": [], "write": [], "read": []})
        row["bytes"].append(path.stat().st_size)
        row["write"].append(wrote)
        row["read"].append(time.perf_counter() - start)
        return back

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for n, fid in enumerate(ids):
            mesh = dataset[fid].scan
            mesh = Mesh(mesh.vertices.astype(np.float32), mesh.faces, mesh.colors)
            sizes["vertices"].append(mesh.n_vertices)
            sizes["faces"].append(mesh.n_faces)
            ply = timed("ply_float32", folder / "s.ply",
                        mesh, lambda p, m: write_mesh(p, m, positions="float"))
            for faces_name, faces in (("as_stored", mesh.faces),
                                      ("sorted", sort_faces(mesh.faces))):
                variant = Mesh(mesh.vertices, faces, mesh.colors)
                for level in levels:
                    form = f"compact_{faces_name}_level{level or 'default'}"
                    back = timed(form, folder / "s.npz", variant,
                                 lambda p, m, lv=level: write_mesh(p, m, level=lv or None))
                    if not (np.array_equal(back.vertices, ply.vertices)
                            and np.array_equal(back.faces, faces)):
                        raise InputError(f"the compact file of {fid} did not read back exactly",
                                         subject)
            log(f"scan {n + 1}/{len(ids)}: {fid}")
    ply_bytes = float(np.mean(forms["ply_float32"]["bytes"]))
    subject_mb = {p.name: round(_disk_mb(p), 2) for p in sorted(subject.iterdir())}
    subject_mb["total"] = round(_disk_mb(subject), 2)
    return {
        "subject": str(subject), "scans": ids,
        "vertices_mean": float(np.mean(sizes["vertices"])),
        "faces_mean": float(np.mean(sizes["faces"])),
        "forms": {form: {"bytes_mean": float(np.mean(r["bytes"])),
                         "ratio_to_ply": float(np.mean(r["bytes"]) / ply_bytes),
                         "write_s_mean": float(np.mean(r["write"])),
                         "read_s_mean": float(np.mean(r["read"]))}
                  for form, r in forms.items()},
        "subject_mb": subject_mb,
    }


def format_summary(result: dict) -> str:
    lines = [f"{len(result['scans'])} scans of {result['subject']}: "
             f"{result['vertices_mean']:.0f} vertices, {result['faces_mean']:.0f} faces on "
             "average",
             f"{'form':<34}{'KB':>9}{'x PLY':>8}{'write s':>9}{'read s':>8}"]
    for form, r in result["forms"].items():
        lines.append(f"{form:<34}{r['bytes_mean'] / 1e3:>9.0f}{r['ratio_to_ply']:>8.3f}"
                     f"{r['write_s_mean']:>9.3f}{r['read_s_mean']:>8.3f}")
    lines.append("subject MB: " + ", ".join(f"{k} {v:g}" for k, v in
                                            result["subject_mb"].items()))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--subject", type=Path, required=True, help="a subject directory")
    parser.add_argument("--scans", type=int, default=8, help="scans to write and read")
    parser.add_argument("--levels", default="1,4,6",
                        help="zlib levels of the compact form, comma-separated (0: numpy's "
                             "default)")
    parser.add_argument("--json", type=Path, default=None, help="write the result here")
    args = parser.parse_args(argv)
    try:
        levels = [int(x) for x in args.levels.split(",") if x.strip()]
    except ValueError:
        parser.error("--levels must be comma-separated integers")
    if not levels or any(not 0 <= lv <= 9 for lv in levels):
        parser.error("--levels must be 0 to 9")
    if args.scans < 1:
        parser.error("--scans must be >= 1")
    return report("bench_mesh_arrays",
                  lambda log: bench(args.subject, args.scans, levels, log=log),
                  format_summary, args.json)


if __name__ == "__main__":
    sys.exit(main())
