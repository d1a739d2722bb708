"""Where the body was a moment ago: the poses of a sequence at ``t - l`` for a few lags ``l``
(seconds), the input of the surface's opt-in recent-motion encoding
(:mod:`scanimate.nets.motion_encoding`, docs/method.md#recent-motion).

Times come from frame numbers and frame rates, not from file order: a frame ``<seq>_<n>`` of a
subject is at ``n / fps`` with the sequence's rate (``subject.json``'s ``motions[seq].fps``,
else its ``fps``, else :data:`DEFAULT_FPS`), so a sequence with frames left out (every third
scan, held-out frames) still has the right times. Between two frames the pose is slerped per
joint and the translation interpolated linearly; before a sequence's first frame it is that
frame (the body held still before it), except for a sequence that ``subject.json`` says was
playing in a loop before its first frame (``motions[seq].lead_in`` > 0, written by ``scanimate
synth --cloth-lead-in``): there the past before the first frame is the sequence's own end, one
period (``motions[seq].frames`` / fps) earlier, as the simulated cloth saw it.

A sequence by name need not be one in time: scans from a booth, named ``pose_01 ...``, are
separate poses. A sequence is therefore cut into *stretches* where a frame does not follow on
from the one before it: where the body's joints would have turned faster than a body does
(:func:`joint_speed` over ``break_speed``). Each stretch starts still. (The scans themselves
are not asked: a sparse sequence's scans are often far apart, though its times are right.)
:func:`history_share` says how many frames have a past to learn from; a run whose training
frames mostly lack one sees the pose alone (docs/method.md#recent-motion).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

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


def sequence_periods(subject: SubjectDir) -> dict[str, float]:
    """Period (seconds) of each sequence that played in a loop before its first frame
    (``motions[seq].lead_in`` > 0 and ``motions[seq].frames`` known; module docstring)."""
    rates = sequence_rates(subject)
    out = {}
    for seq, info in (subject.meta.motions or {}).items():
        if (isinstance(info, dict) and seq in rates and (info.get("lead_in") or 0) > 0
                and (info.get("frames") or 0) > 0):
            out[seq] = float(info["frames"]) / rates[seq]
    return out


def joint_speed(pose_a: np.ndarray, pose_b: np.ndarray, seconds: float) -> float:
    """How fast a body turned its joints between two poses: the mean over the 23 non-root
    joints of the angle between their rotations, over the time between them.

    Args:
        pose_a, pose_b: (72,) axis-angle, radians.
        seconds: the time between them (> 0).

    Returns:
        radians per second.
    """
    a = Rotation.from_rotvec(np.asarray(pose_a, dtype=np.float64).reshape(-1, 3)[1:])
    b = Rotation.from_rotvec(np.asarray(pose_b, dtype=np.float64).reshape(-1, 3)[1:])
    return float(np.mean((a.inv() * b).magnitude()) / float(seconds))


def subject_stretches(subject: SubjectDir, break_speed: float
                      ) -> list[tuple[list[str], np.ndarray, np.ndarray, np.ndarray]]:
    """The subject's frames (every split) as stretches that follow on in time (module
    docstring): each sequence in frame order, cut before a frame whose :func:`joint_speed`
    from the frame before exceeds ``break_speed``.

    Returns:
        per stretch: its frame ids, (T, 72) poses, (T, 3) translations (the fits' unit) and
        (T,) times (seconds), in time order.
    """
    rates = sequence_rates(subject)
    by_seq: dict[str, list[tuple[int, str]]] = {}
    for frame in subject.frame_ids():
        seq, index = parse_frame_id(frame)
        by_seq.setdefault(seq, []).append((index, frame))
    out = []
    for seq, frames in by_seq.items():
        frames.sort()
        fits = [subject.read_fit(frame) for _, frame in frames]
        times = np.array([index for index, _ in frames], dtype=np.float64) / rates[seq]
        cut = [0]
        for k in range(1, len(frames)):
            gap = times[k] - times[k - 1]
            if gap <= 0 or joint_speed(fits[k - 1][0], fits[k][0], gap) > break_speed:
                cut.append(k)
        cut.append(len(frames))
        for lo, hi in zip(cut[:-1], cut[1:], strict=True):
            out.append(([frame for _, frame in frames[lo:hi]],
                        np.stack([np.asarray(f[0], dtype=np.float64).reshape(-1)
                                  for f in fits[lo:hi]]),
                        np.stack([np.asarray(f[1], dtype=np.float64).reshape(-1)
                                  for f in fits[lo:hi]]),
                        times[lo:hi]))
    return out


def _looped(subject: SubjectDir, stretches: list) -> list:
    """``stretches`` with, for each that starts a looping sequence (:func:`sequence_periods`)
    at its frame 0, the sequence's last stretch one period earlier put before it: per stretch
    (ids, poses, trans, times, n), where the first n of the arrays' T + n rows are that lead."""
    periods = sequence_periods(subject)
    last: dict[str, tuple] = {}
    for stretch in stretches:
        last[parse_frame_id(stretch[0][0])[0]] = stretch  # in frame order: the last one wins
    out = []
    for ids, poses, trans, times in stretches:
        seq, first = parse_frame_id(ids[0])
        lead = last[seq] if seq in periods and first == 0 else None
        if lead is None:
            out.append((ids, poses, trans, times, 0))
            continue
        before = lead[3] - periods[seq]
        keep = before < times[0]
        out.append((ids, np.concatenate([lead[1][keep], poses]),
                    np.concatenate([lead[2][keep], trans]),
                    np.concatenate([before[keep], times]), int(keep.sum())))
    return out


def history_share(root: str | Path, lags: tuple[float, ...], break_speed: float,
                  frame_ids: list[str] | None = None) -> tuple[int, int]:
    """How many of ``frame_ids`` (default: the training split) have a past to learn the
    recent motion from: an earlier frame of their stretch (:func:`subject_stretches`) at most
    the longest lag before them.

    Returns:
        (frames with a past, frames asked about that the subject has).
    """
    subject = SubjectDir.open(root)
    wanted = set(subject.splits().get("train", []) if frame_ids is None else frame_ids)
    reach = max((float(lag) for lag in lags), default=0.0)
    with_past = total = 0
    for ids, _, _, times, n in _looped(subject, subject_stretches(subject, break_speed)):
        for k, frame in enumerate(ids, start=n):
            if frame in wanted:
                total += 1
                with_past += int(k > 0 and times[k] - times[k - 1] <= reach + 1e-9)
    return with_past, total


def subject_history(root: str | Path, lags: tuple[float, ...], metres_per_unit: float = 1.0,
                    break_speed: float = float("inf")
                    ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """The recent motion of every frame of a subject, from its body fits.

    Every frame of every split takes part (a training frame's past may be a held-out frame).
    Each stretch (:func:`subject_stretches`, cut at ``break_speed`` rad/s) starts still, but
    the first of a sequence that played in a loop (module docstring).

    Args:
        root: the subject folder.
        lags: L lags, seconds.
        metres_per_unit: the fits' translation unit in metres (the factor its dataset found).
        break_speed: see :func:`subject_stretches`.

    Returns:
        frame id -> (pose (72,), transl (3,) metres, past pose (L, 72), past transl (L, 3)
        metres), float64.
    """
    subject = SubjectDir.open(root)
    out = {}
    for ids, poses, trans, times, n in _looped(subject, subject_stretches(subject, break_speed)):
        trans = trans * float(metres_per_unit)
        past_p, past_t = past_poses(poses, trans, times, lags)
        for k, frame in enumerate(ids, start=n):
            out[frame] = (poses[k], trans[k], past_p[k], past_t[k])
    return out
