"""Where the body was a moment ago: the poses of a sequence at ``t - l`` for a few lags ``l``
(seconds), the input of the surface's opt-in recent-motion encoding
(:mod:`scanimate.nets.motion_encoding`, docs/method.md#recent-motion).

Times come from frame numbers and frame rates, not from file order: a frame ``<seq>_<n>`` of a
subject is at ``n / fps`` with the sequence's rate (``subject.json``'s ``motions[seq].fps``,
else its ``fps``, else :data:`DEFAULT_FPS`), so a sequence with frames left out (every third
scan, held-out frames) still has the right times. Between two frames the pose is slerped per
joint and the translation interpolated linearly; before a sequence's first frame it is that
frame (the body held still before it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scanimate.body.skeleton import NUM_POSE
from scanimate.data.motion import blend_frames
from scanimate.data.subject_dir import SubjectDir, parse_frame_id

DEFAULT_FPS = 30.0
"""Frame rate assumed for a subject's sequence that states none."""


def poses_at(poses: np.ndarray, trans: np.ndarray, times: np.ndarray, query: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """A sequence's pose and translation at the ``query`` times.

    Args:
        poses: (T, 72) axis-angle, radians; trans: (T, 3) metres; times: (T,) seconds,
            increasing.
        query: (Q,) seconds; clamped to ``[times[0], times[-1]]``.

    Returns:
        (Q, 72) poses (per joint slerped between the two frames around each time) and (Q, 3)
        translations (linear).
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(len(poses), NUM_POSE)
    trans = np.asarray(trans, dtype=np.float64).reshape(len(trans), 3)
    times = np.asarray(times, dtype=np.float64)
    query = np.clip(np.asarray(query, dtype=np.float64), times[0], times[-1])
    if len(times) > 1 and not np.all(np.diff(times) > 0):
        raise ValueError("times must increase")
    hi = np.clip(np.searchsorted(times, query, side="right"), 1, max(len(times) - 1, 1))
    lo = hi - 1
    if len(times) == 1:
        lo = hi = np.zeros_like(hi)
    span = np.where(times[hi] > times[lo], times[hi] - times[lo], 1.0)
    return blend_frames(poses, trans, lo, hi, np.clip((query - times[lo]) / span, 0.0, 1.0))


def past_poses(poses: np.ndarray, trans: np.ndarray, times: np.ndarray, lags: tuple[float, ...]
               ) -> tuple[np.ndarray, np.ndarray]:
    """Every frame's pose and translation ``l`` seconds earlier, per lag.

    Args:
        poses: (T, 72); trans: (T, 3) metres; times: (T,) seconds, increasing.
        lags: L lags, seconds (> 0).

    Returns:
        (T, L, 72) and (T, L, 3).
    """
    lags = tuple(float(lag) for lag in lags)
    if not lags or min(lags) <= 0:
        raise ValueError(f"lags must be positive seconds, got {lags}")
    times = np.asarray(times, dtype=np.float64)
    query = (times[:, None] - np.asarray(lags)[None]).reshape(-1)
    p, t = poses_at(poses, trans, times, query)
    return p.reshape(len(times), len(lags), NUM_POSE), t.reshape(len(times), len(lags), 3)


def sequence_rates(subject: SubjectDir) -> dict[str, float]:
    """Frames per second of each of the subject's sequences (see the module docstring)."""
    meta = subject.meta
    rates = {}
    for frame in subject.frame_ids():
        seq, _ = parse_frame_id(frame)
        info = meta.motions.get(seq) or {}
        fps = info.get("fps") if isinstance(info, dict) else None
        rates[seq] = float(fps or meta.fps or DEFAULT_FPS)
    return rates


def subject_history(root: str | Path, lags: tuple[float, ...], metres_per_unit: float = 1.0
                    ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """The recent motion of every frame of a subject, from its body fits.

    Every frame of every split takes part (a training frame's past may be a held-out frame).

    Args:
        root: the subject folder.
        lags: L lags, seconds.
        metres_per_unit: the fits' translation unit in metres (the factor its dataset found).

    Returns:
        frame id -> (pose (72,), transl (3,) metres, past pose (L, 72), past transl (L, 3)
        metres), float64.
    """
    subject = SubjectDir.open(root)
    rates = sequence_rates(subject)
    by_seq: dict[str, list[tuple[int, str]]] = {}
    for frame in subject.frame_ids():
        seq, index = parse_frame_id(frame)
        by_seq.setdefault(seq, []).append((index, frame))
    out = {}
    for seq, frames in by_seq.items():
        frames.sort()
        fits = [subject.read_fit(frame) for _, frame in frames]
        poses = np.stack([f[0] for f in fits])
        trans = np.stack([f[1] for f in fits]) * float(metres_per_unit)
        times = np.array([index for index, _ in frames], dtype=np.float64) / rates[seq]
        past_p, past_t = past_poses(poses, trans, times, lags)
        for k, (_, frame) in enumerate(frames):
            out[frame] = (poses[k], trans[k], past_p[k], past_t[k])
    return out
