"""Build ``scanimate/fit/assets/pose_prior.npz``: the Gaussian pose prior of body fitting,
from the CMU motion-capture clips the project ships (retargeted to the 24-joint skeleton of
anny24, resampled to 30 fps, mirrored left/right). Deterministic; run it again after changing
the clips or the retargeting::

    python scripts/build_pose_prior.py [--out PATH]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from scanimate.body.loaders import load_body_model
from scanimate.data.motion import BUILTIN_MOTIONS, load_motion
from scanimate.fit.prior import PRIOR_PATH, PosePrior, mirror_poses


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=PRIOR_PATH)
    args = parser.parse_args()
    body = load_body_model("anny24")
    clips = sorted(n for n in BUILTIN_MOTIONS if n.startswith("cmu_"))
    poses = [load_motion(name, body, fps=30.0).poses for name in clips]
    poses = np.concatenate(poses + [mirror_poses(p) for p in poses])
    prior = PosePrior.from_poses(poses, info={"clips": clips, "fps": 30, "mirrored": True})
    prior.save(args.out)
    print(f"{args.out}: {prior.info['frames']} poses from {', '.join(clips)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
