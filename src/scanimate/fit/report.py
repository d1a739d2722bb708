"""``fit_report.json`` and ``fit_report.html``: what the fitter did to each frame.

Per frame: the mean distance of the body outside its scan (mm: clothing is outside the body,
so this should be near 0), the median point-to-plane distance of the scan to the body (mm: the
clothing's thickness and the scanner's noise), the seconds spent, and whether tracking lost
the frame and it was re-fitted, whether it was fitted from the starting hypotheses (``start``:
a first frame, or a scan that is not a small step from the previous one, ``step_mm``), its
checks (:mod:`scanimate.fit.checks`: ``feet_gap_mm``, the share of the scan farther than a
distance from the body, in all and per region, a pose jump) and why it was re-fitted after them
(``refitted_for``). Rejected frames are listed with their reason (and their checks). Pictures show
the scan, the fitted body, and the body over the scan (red where it pokes out) for a few
frames.
"""

from __future__ import annotations

import html
from dataclasses import asdict

import numpy as np
import torch

from scanimate.body.model import BodyModel
from scanimate.fit.fitter import FitOptions, FitResult

PICTURE_FRAMES = 4


def report_dict(result: FitResult, options: FitOptions, split: dict) -> dict:
    """The JSON report."""
    frames = [{"id": f.file.id, "file": f.file.path.name, "sequence": f.file.seq,
               "outside_mm": round(f.outside_mm, 3), "scan_median_mm": round(f.median_mm, 3),
               "seconds": round(f.seconds, 3), "refitted": f.reinitialised,
               "floor": f.floor, "start": "hypotheses" if f.fresh else "previous",
               "step_mm": None if f.step is None else round(1000 * f.step, 1),
               "checks": f.check.to_json() if f.check is not None else None,
               "refitted_for": f.refit_reasons} for f in result.fits]
    outside = np.array([f.outside_mm for f in result.fits])
    return {
        "frames": frames,
        "rejected": result.rejected,
        "reject_threshold_mm": options.reject_mm,
        "summary": {"frames": len(frames), "rejected": len(result.rejected),
                    "refitted": int(sum(f.reinitialised for f in result.fits)),
                    "started_fresh": int(sum(f.fresh for f in result.fits)),
                    "refitted_after_checks": int(sum(bool(f.refit_reasons)
                                                     for f in result.fits)),
                    "outside_mm_mean": round(float(outside.mean()), 3),
                    "outside_mm_max": round(float(outside.max()), 3),
                    "scan_median_mm_mean": round(float(np.mean(
                        [f.median_mm for f in result.fits])), 3)},
        "world": result.world.to_json(),
        "detected": result.detected,
        "betas": [round(float(b), 6) for b in result.betas],
        "split": {k: len(v) for k, v in split.items()},
        "seconds": {k: round(v, 3) for k, v in result.seconds.items()},
        "settings": asdict(options),
        "warnings": result.warnings,
    }


def fit_pictures(result: FitResult, body: BodyModel, count: int = PICTURE_FRAMES
                 ) -> dict[str, np.ndarray]:
    """``fit_overlay.png``: for ``count`` frames spread over the sequence, the scan, the fitted
    body, and the two together (the body red, the scan grey)."""
    from scanimate.render.raster import contact_sheet, render, render_body_over_scan

    picks = np.unique(np.round(np.linspace(0, len(result.fits) - 1,
                                           min(count, len(result.fits)))).astype(int))
    tiles, labels = [], []
    for k in picks:
        fit = result.fits[int(k)]
        scan = result.frames[fit.file.id].mesh
        with torch.no_grad():
            verts = body.forward(torch.as_tensor(fit.pose[None], dtype=torch.float32),
                                 torch.as_tensor(result.betas, dtype=torch.float32),
                                 torch.as_tensor(fit.transl[None], dtype=torch.float32)
                                 ).vertices[0].numpy().astype(np.float64)
        box = np.stack([np.minimum(scan.vertices.min(0), verts.min(0)),
                        np.maximum(scan.vertices.max(0), verts.max(0))])
        tiles += [render(scan.vertices, scan.faces, scan.colors, (200, 280), 0.5, box),
                  render(verts, body.faces, None, (200, 280), 0.5, box),
                  render_body_over_scan(scan.vertices, scan.faces, verts, body.faces,
                                        (200, 280), 0.5, box)]
        labels += [f"{fit.file.id} scan", f"fit ({fit.outside_mm:.1f} mm out)", "body over scan"]
    return {"fit_overlay.png": contact_sheet(tiles, labels, columns=6)}


def report_html(report: dict) -> str:
    """A standalone page of the report (tables and the overlay picture)."""
    rows = "".join(
        f"<tr><td>{html.escape(f['id'])}</td><td>{f['outside_mm']:.2f}</td>"
        f"<td>{f['scan_median_mm']:.2f}</td><td>{f['seconds']:.2f}</td>"
        f"<td>{'yes' if f['refitted'] else ''}</td><td>{html.escape(f.get('start', ''))}</td>"
        f"<td>{html.escape('; '.join(f.get('refitted_for') or []))}</td></tr>"
        for f in report["frames"])
    rejected = "".join(f"<li><b>{html.escape(r['id'])}</b> ({html.escape(r['file'])}): "
                       f"{html.escape(r['reason'])}</li>" for r in report["rejected"])
    s, w = report["summary"], report["world"]
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>fit report</title>
<style>body{{font-family:sans-serif;max-width:1200px;margin:auto}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:2px 8px;text-align:right}}
</style></head><body><h1>Body fit</h1>
<p>{s['frames']} frames fitted, {s['rejected']} rejected, {s['refitted']} re-fitted after
tracking lost them, {s.get('started_fresh', 0)} fitted from the starting hypotheses (a first
frame, or a scan that is not a small step from the previous one),
{s.get('refitted_after_checks', 0)} re-fitted after failing a check. Body outside the scan:
mean {s['outside_mm_mean']:.2f} mm, worst
{s['outside_mm_max']:.2f} mm. Scans in {html.escape(w['units'])} ({report['detected']['units']}),
up axis {html.escape(w['up'])} ({report['detected']['up']}). Time {report['seconds']['total']:.1f}
s, {report['seconds']['per_frame']:.2f} s per frame.</p>
<h2>Rejected frames (outside threshold {report['reject_threshold_mm']:g} mm; feet, unexplained
scan and pose-jump checks)</h2>
<ul>{rejected or '<li>none</li>'}</ul>
<h2>The fit over the scan</h2><img src="fit_overlay.png" style="max-width:100%">
<h2>Per frame</h2><table><tr><th>frame</th><th>body outside scan (mm)</th>
<th>scan to body, median (mm)</th><th>seconds</th><th>re-fitted</th><th>start</th>
<th>re-fitted after the checks, for</th></tr>{rows}</table>
</body></html>"""
