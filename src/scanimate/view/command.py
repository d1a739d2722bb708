"""``scanimate view RUN|GLB|VIEWER_DIR [--motion M ...] [--out DIR] [--port 8000] [--no-serve]``:
the avatar in a web browser.

Writes a self-contained static folder (index.html, the GLB files, three.js; nothing is fetched
from the network) and serves it on 127.0.0.1, printing the address, until Ctrl-C. The page shows
the rigged avatar with its vertex colours, every animation in the file (the motions and the
held-out sequences), play/pause, a frame scrubber, speed, the skeleton, the per-frame SCANimate
surface and, for an evaluated run (``--metrics``), the error colours. See docs/viewer.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scanimate.errors import ConfigError, InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", type=Path,
                        help="a run directory, a rigged .glb (scanimate export) or a viewer "
                             "folder written before (served as it is)")
    parser.add_argument("--out", type=Path, default=None,
                        help="the viewer folder (default: RUN/viewer or GLB_viewer/)")
    parser.add_argument("--motion", action="append", default=None,
                        help="a motion to add as an animation (built-in name or file); repeat "
                             "for several (default: cmu_01_01 and cmu_01_03)")
    parser.add_argument("--frames", default="0:600", help="frame range A:B of each motion")
    parser.add_argument("--stride", type=int, default=4, help="take every N-th motion frame")
    parser.add_argument("--joint-map", type=Path, default=None, metavar="FILE",
                        help="BVH only: JSON mapping SMPL joint names to the motion's joints")
    parser.add_argument("--no-held-out", action="store_true",
                        help="leave out the subject's held-out sequences")
    parser.add_argument("--animation", type=Path, default=None, metavar="DIR",
                        help="an animate output folder: its meshes are the SCANimate surface")
    parser.add_argument("--surface-frames", type=int, default=8,
                        help="without --animation: pose the surface on N frames of the first "
                             "motion (0: none); with it: take at most N of its meshes")
    parser.add_argument("--metrics", type=Path, default=None, metavar="JSON",
                        help="scanimate eval --json output: show the error colours (default: "
                             "RUN/metrics.json or RUN/../metrics.json when it names this run)")
    parser.add_argument("--eval-frames", type=int, default=2, help="evaluated frames per split")
    parser.add_argument("--data", type=Path, default=None,
                        help="subject directory (default: the run's)")
    parser.add_argument("--res", type=int, default=128, help="mesh on ~R^3 cubic cells")
    parser.add_argument("--port", type=int, default=8000, help="port on 127.0.0.1 (0: any)")
    parser.add_argument("--no-serve", action="store_true", help="write the folder only")
    parser.add_argument("--device", default="auto")


def evaluation_of(run_dir: Path) -> Path | None:
    """``metrics.json`` in the run folder or next to it (the demo's layout) when it is the
    evaluation of this run (its "run" entry names the same folder), else None."""
    import json

    for path in (run_dir / "metrics.json", run_dir.parent / "metrics.json"):
        try:
            named = json.loads(path.read_text(encoding="utf-8")).get("run")
        except (OSError, ValueError, AttributeError):
            continue
        if named and Path(named).resolve() == run_dir.resolve():
            return path
    return None


def run(args: argparse.Namespace) -> int:
    from scanimate.view.site import is_viewer_folder

    source = Path(args.source)
    if not source.exists():
        raise InputError("not found (expected a run directory, a .glb or a viewer folder)",
                         source)
    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port must be 0..65535, got {args.port}")
    if args.stride < 1 or args.res < 16 or args.surface_frames < 0 or args.eval_frames < 1:
        raise ConfigError("--stride must be >= 1, --res >= 16, --surface-frames >= 0 and "
                          "--eval-frames >= 1")
    if source.is_dir() and is_viewer_folder(source) and args.out is None:
        folder = source
    elif source.is_file():
        from scanimate.view.build import build_from_glb

        if source.suffix.lower() != ".glb":
            raise InputError("expected a .glb written by scanimate export", source)
        folder = args.out or source.with_name(f"{source.stem}_viewer")
        build_from_glb(folder, source, args.animation)
    else:
        from scanimate.utils.device import resolve_device
        from scanimate.view.build import ViewerSpec, build_from_run

        if not (source / "config.yaml").is_file():
            raise InputError("not a run directory (no config.yaml) nor a viewer folder", source)
        metrics = args.metrics or evaluation_of(source)
        if metrics is not None and args.metrics is None:
            print(f"error colours from {metrics}")
        spec = ViewerSpec(
            motions=args.motion or ["cmu_01_01", "cmu_01_03"], frames=args.frames,
            stride=args.stride, held_out=not args.no_held_out, resolution=args.res,
            animation=args.animation, surface_frames=args.surface_frames,
            metrics=metrics, eval_frames=args.eval_frames, joint_map=args.joint_map)
        folder = args.out or source / "viewer"
        build_from_run(folder, source, spec, resolve_device(args.device), args.data)
    print(f"viewer written to {folder}/index.html")
    if args.no_serve:
        return 0
    from scanimate.view.serve import make_server

    server = make_server(folder, args.port)
    print(f"viewer: http://127.0.0.1:{server.server_address[1]}/ (Ctrl-C to stop)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("stopped")
    finally:
        server.server_close()
    return 0
