"""``RUN/poses_report.json`` and ``RUN/poses_report.html``: the training frames' poses as the
run refined them, beside the fit that ``scanimate fit`` wrote (the run's companion of the
subject's ``fit_report.html``; docs/method.md#poses-refined-in-training).

Per training frame: the largest change of any joint's rotation from the fit (degrees, and which
joint), the change of the translation (mm) and, for the "refit" method, the scan's median
distance to the avatar in each round before and after the round's refinement (mm; the first
round's "before" is the fit's pose). The frames are listed most moved first. The picture shows,
for the frames moved most, the scan with the fitted body over it and the scan with the refined
body (the body red; grey where it lies inside the scan).
"""

from __future__ import annotations

import html

import numpy as np
import torch

from scanimate.body.skeleton import JOINT_NAMES
from scanimate.models.frame_poses import FramePoses

PICTURE_FRAMES = 4


def skeleton_change(poses: FramePoses, body) -> dict | None:
    """How far a refined skeleton (``poses.betas``) moved each rest joint from the fit's
    (mm, by joint name, and the mean); None when training kept the fit's skeleton."""
    if poses.betas is None:
        return None
    with torch.no_grad():
        new = body.shape(poses.betas)[1][0]
        old = body.shape(poses.fit_betas)[1][0]
    moved = (1000.0 * (new - old).norm(dim=-1)).double().numpy()
    return {"rest_joint_change_mm_mean": round(float(moved.mean()), 2),
            "rest_joint_change_mm": {name: round(float(moved[j]), 2)
                                     for j, name in enumerate(JOINT_NAMES)}}


def report_dict(poses: FramePoses, method: str, rounds: list[dict],
                distances: list[np.ndarray], skeleton: dict | None = None) -> dict:
    """The JSON report.

    Args:
        poses: the run's refined and fitted training poses.
        method: ``poses.method`` ("refit" or "gradient").
        rounds: the refit rounds' summaries (iteration, frames, kept, before_mm, after_mm,
            seconds), in order; empty for the gradient method.
        distances: per round, (N, 2) the scan's median distance to the avatar before and after
            the round, mm (NaN for a frame the round did not refine), rows in ``poses.ids``'s
            order.
        skeleton: :func:`skeleton_change`, for a run that refined its skeleton.
    """
    angles = poses.joint_change_degrees()
    moved = poses.translation_change_mm()
    frames = []
    for row, fid in enumerate(poses.ids):
        joint = int(angles[row].argmax())
        entry = {"id": fid, "max_joint_change_deg": round(float(angles[row, joint]), 2),
                 "joint": JOINT_NAMES[joint],
                 "root_change_deg": round(float(angles[row, 0]), 2),
                 "transl_change_mm": round(float(moved[row]), 2),
                 "scan_to_avatar_mm": [[_mm(d[row, 0]), _mm(d[row, 1])] for d in distances]}
        frames.append(entry)
    frames.sort(key=lambda f: -f["max_joint_change_deg"])
    joint_mean = angles.mean(axis=0)
    return {
        "method": method,
        "frames": frames,
        "summary": {"frames": len(poses.ids),
                    "max_joint_change_deg_mean": round(float(angles.max(axis=1).mean()), 2),
                    "transl_change_mm_mean": round(float(moved.mean()), 2),
                    "joint_change_deg_mean": {name: round(float(joint_mean[j]), 2)
                                              for j, name in enumerate(JOINT_NAMES)}},
        "rounds": rounds,
        **({} if skeleton is None else {"skeleton": skeleton}),
    }


def _mm(value: float) -> float | None:
    return None if not np.isfinite(value) else round(float(value), 3)


def report_pictures(poses: FramePoses, subject, count: int = PICTURE_FRAMES
                    ) -> dict[str, np.ndarray]:
    """``poses_overlay.png``: for the ``count`` frames whose largest joint change is greatest,
    the scan with the fitted body over it and with the refined body over it.

    Args:
        poses: the refined and fitted poses; subject: the training
            :class:`scanimate.data.subject.Subject` (its frames in ``poses.ids``'s order).
    """
    from scanimate.render.raster import contact_sheet, render_body_over_scan

    order = np.argsort(-poses.rotation_change_degrees())[:count]
    betas = torch.as_tensor(np.asarray(subject.betas), dtype=torch.float32)
    refined_betas = betas if poses.betas is None else torch.as_tensor(poses.betas,
                                                                       dtype=torch.float32)
    faces = np.asarray(subject.body.faces)
    tiles, labels = [], []
    for row in order:
        scan = subject.frames[int(row)].scan
        with torch.no_grad():
            verts = [subject.body.forward(torch.as_tensor(p[None], dtype=torch.float32), b,
                                          torch.as_tensor(t[None], dtype=torch.float32)
                                          ).vertices[0].numpy().astype(np.float64)
                     for p, t, b in ((poses.fit_pose[row], poses.fit_transl[row], betas),
                                     (poses.pose[row], poses.transl[row], refined_betas))]
        box = np.stack([np.minimum(scan.vertices.min(0), np.minimum(*[v.min(0) for v in verts])),
                        np.maximum(scan.vertices.max(0), np.maximum(*[v.max(0) for v in verts]))])
        for name, v in zip(("fit", "refined"), verts, strict=True):
            tiles.append(render_body_over_scan(scan.vertices, scan.faces, v, faces, (200, 280),
                                               0.5, box))
            labels.append(f"{poses.ids[int(row)]} {name}")
    return {"poses_overlay.png": contact_sheet(tiles, labels, columns=4)}


def report_html(report: dict) -> str:
    """A standalone page of the report (tables and the overlay picture)."""
    rounds = report["rounds"]
    head = "".join(f"<th>round {k + 1} before (mm)</th><th>round {k + 1} after (mm)</th>"
                   for k in range(len(rounds)))

    def cells(f: dict) -> str:
        return "".join(f"<td>{'' if b is None else f'{b:.2f}'}</td>"
                       f"<td>{'' if a is None else f'{a:.2f}'}</td>"
                       for b, a in f["scan_to_avatar_mm"])

    rows = "".join(
        f"<tr><td>{html.escape(f['id'])}</td><td>{f['max_joint_change_deg']:.1f}</td>"
        f"<td>{html.escape(f['joint'])}</td><td>{f['root_change_deg']:.1f}</td>"
        f"<td>{f['transl_change_mm']:.1f}</td>{cells(f)}</tr>" for f in report["frames"])
    round_rows = "".join(
        f"<li>round {k + 1} at step {r['iteration']}: {r['kept']} of {r['frames']} frames "
        f"changed, scan to avatar {r['before_mm']:.2f} &rarr; {r['after_mm']:.2f} mm (mean of "
        f"the frames' medians), {r['seconds']:.0f} s</li>" for k, r in enumerate(rounds))
    none = ("<li>none (the gradient method moves the poses with f's steps)</li>"
            if report["method"] == "gradient" else
            "<li>none recorded (a run resumed after its rounds keeps their poses, not their "
            "figures)</li>")
    s = report["summary"]
    skeleton = ""
    if "skeleton" in report:
        k = report["skeleton"]
        most = ", ".join(f"{html.escape(n)} {v:.1f} mm" for n, v in sorted(
            k["rest_joint_change_mm"].items(), key=lambda kv: -kv[1])[:6])
        skeleton = (f"<p>Training also refined the skeleton (<code>poses.skeleton</code>): "
                    f"the rest joints moved {k['rest_joint_change_mm_mean']:.1f} mm on average "
                    f"from the fit's; most: {most}.</p>")
    joints = ", ".join(f"{html.escape(k)} {v:.1f}&deg;"
                       for k, v in sorted(s["joint_change_deg_mean"].items(),
                                          key=lambda kv: -kv[1])[:8])
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>training poses</title>
<style>body{{font-family:sans-serif;max-width:1200px;margin:auto}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:2px 8px;text-align:right}}
</style></head><body><h1>Training poses refined with the avatar</h1>
<p>{s['frames']} training frames, method {html.escape(report['method'])}. The fit (the
subject's <code>fit_report.html</code>) is where each frame started; training moved the largest
joint of a frame by {s['max_joint_change_deg_mean']:.1f}&deg; on average and the translation by
{s['transl_change_mm_mean']:.1f} mm. Joints moved most, mean over the frames: {joints}.</p>
{skeleton}<h2>Rounds</h2><ul>{round_rows or none}</ul>
<h2>The frames moved most: fit and refined body over the scan</h2>
<img src="poses_overlay.png" style="max-width:100%">
<h2>Per frame (most moved first)</h2><table><tr><th>frame</th><th>largest joint change
(&deg;)</th><th>joint</th><th>root change (&deg;)</th><th>translation change (mm)</th>{head}
</tr>{rows}</table></body></html>"""


def write_pose_report(run, poses: FramePoses, subject, method: str, rounds: list[dict],
                      distances: list[np.ndarray]) -> None:
    """Write ``poses_report.json``, ``poses_overlay.png`` and ``poses_report.html`` into the
    run directory (the page last, so a page on disk has its picture)."""
    from scanimate.render.raster import write_png
    from scanimate.utils.io import atomic_write_json, atomic_write_text

    report = report_dict(poses, method, rounds, distances, skeleton_change(poses, subject.body))
    atomic_write_json(run.pose_report_path, report)
    for name, image in report_pictures(poses, subject).items():
        write_png(run.root / name, image)
    atomic_write_text(run.pose_report_html_path, report_html(report))
