"""One tiny trained run (and its evaluation) shared by the viewer and Blender tests of a session.

Built on the session's ``tiny_subject`` (``scanimate synth --preset tiny``) with a few
iterations per stage: about 20 s on 2 cores. The avatar is rough but has the right shape, a
texture field and a 24-joint skeleton, which is all these tests look at.
"""

from __future__ import annotations

from pathlib import Path

TINY_TRAIN = ["skinning.net.widths=[32,32,32]", "skinning.scan_points=300",
              "skinning.body_points=300", "skinning.smooth_triangles=100",
              "skinning.pretrain.epochs=1", "skinning.joint.epochs=1",
              "geometry.iterations=40", "geometry.net.widths=[64,64,64,64]",
              "geometry.surface_points=500", "geometry.box_points=200",
              "geometry.perturbed_points=500", "texture.iterations=30",
              "texture.widths=[32,32,32]", "texture.surface_points=300"]

_CACHE: dict[str, Path] = {}


def tiny_run(subject: Path, root: Path) -> Path:
    """Train (once per session) a tiny run on ``subject`` under ``root``; returns its folder."""
    from scanimate.cli import main

    if "run" not in _CACHE:
        run = root / "run"
        code = main(["train", str(subject), "--out", str(run), "--preset", "fast", "--quiet",
                     "seed=0", *TINY_TRAIN])
        assert code == 0, "tiny training failed"
        _CACHE["run"] = run
    return _CACHE["run"]


def tiny_metrics(run: Path, root: Path) -> Path:
    """``scanimate eval --json`` of the tiny run, one frame per split (once per session)."""
    from scanimate.cli import main

    if "metrics" not in _CACHE:
        path = root / "metrics.json"
        code = main(["eval", str(run), "--split", "both", "--frames", "1", "--res", "32",
                     "--points", "2000", "--no-baselines", "--json", str(path)])
        assert code == 0, "tiny evaluation failed"
        _CACHE["metrics"] = path
    return _CACHE["metrics"]


def tiny_site(subject: Path, root: Path) -> Path:
    """``scanimate view RUN --no-serve`` of the tiny run (once per session): two CMU clips cut
    to 0:240 every 12th frame, the held-out sequences, a 3-frame surface and the error colours
    of one frame per split; returns the folder."""
    from scanimate.cli import main

    if "site" not in _CACHE:
        run = tiny_run(subject, root)
        metrics = tiny_metrics(run, root)
        folder = root / "site"
        code = main(["view", str(run), "--out", str(folder), "--no-serve", "--res", "32",
                     "--frames", "0:240", "--stride", "12", "--surface-frames", "3",
                     "--metrics", str(metrics), "--eval-frames", "1"])
        assert code == 0, "scanimate view failed"
        _CACHE["site"] = folder
    return _CACHE["site"]
