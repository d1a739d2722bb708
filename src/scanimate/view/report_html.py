"""The demo's ``report.html``: a real page (rendered tables, pictures, an inline SVG plot of the
per-frame errors of every method, videos, the viewer) built from the same figures as
``report.md``. No JavaScript and no network: the page is plain HTML + SVG (the embedded viewer
needs a local server, see docs/viewer.md)."""

from __future__ import annotations

import html
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from scanimate.utils.io import atomic_write_text

METHOD_COLORS = {"ours": "#d62728", "global_encoding": "#9467bd", "rigged_scan": "#1f77b4",
                 "naked_body": "#7f7f7f"}
FALLBACK_COLORS = ("#2ca02c", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")

STYLE = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:auto;padding:0 1em;
color:#222;line-height:1.45}table{border-collapse:collapse;margin:.6em 0}
td,th{border:1px solid #ccc;padding:3px 8px}th{background:#f3f3f3}td.num{text-align:right;
font-variant-numeric:tabular-nums}img,video{max-width:100%}figure{display:inline-block;
margin:.4em}figcaption{font-size:90%;color:#555}iframe{width:100%;height:560px;
border:1px solid #ccc}code{background:#f4f4f4;padding:0 3px}.note{color:#555;font-size:90%}
svg text{font-size:11px;font-family:sans-serif}"""


def markdown_table_to_html(text: str) -> str:
    """The markdown tables in ``text`` (``| a | b |`` rows, a ``|---|---:|`` rule after the
    header) as HTML tables; other non-empty lines become paragraphs. Cells are escaped; a
    ``---:`` column is right-aligned."""
    out: list[str] = []
    lines = [line.strip() for line in text.splitlines()]
    i = 0
    while i < len(lines):
        line = lines[i]
        is_rule = i + 1 < len(lines) and set(lines[i + 1]) <= set("|-: ") and "-" in lines[i + 1]
        if line.startswith("|") and is_rule:
            def cells(row: str) -> list[str]:
                return [c.strip() for c in row.strip("|").split("|")]

            header, rule = cells(line), cells(lines[i + 1])
            right = [r.endswith(":") for r in rule]
            rows = ["<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in header) + "</tr>"]
            i += 2
            while i < len(lines) and lines[i].startswith("|"):
                rows.append("<tr>" + "".join(
                    f'<td class="num">{html.escape(c)}</td>' if k < len(right) and right[k]
                    else f"<td>{html.escape(c)}</td>" for k, c in enumerate(cells(lines[i])))
                    + "</tr>")
                i += 1
            out.append("<table>" + "".join(rows) + "</table>")
            continue
        if line:
            out.append(f"<p>{html.escape(line)}</p>")
        i += 1
    return "\n".join(out)


@dataclass
class Series:
    """One line of a plot: a label, a colour and (x, y) points (y None: a gap)."""

    label: str
    color: str
    points: list[tuple[float, float | None]] = field(default_factory=list)


def svg_line_plot(series: Sequence[Series], title: str, x_label: str, y_label: str,
                  x_ticks: Sequence[tuple[float, str]] = (), size: tuple[int, int] = (520, 260)
                  ) -> str:
    """A small line plot as inline SVG (axes from 0 to the data's maximum, a legend)."""
    width, height = size
    left, right, top, bottom = 52, 150, 24, 40
    plot_w, plot_h = width - left - right, height - top - bottom
    xs = [x for s in series for x, y in s.points if y is not None]
    ys = [y for s in series for x, y in s.points if y is not None]
    x_min, x_max = (min(xs), max(xs)) if xs else (0.0, 1.0)
    if x_max == x_min:
        x_min, x_max = x_min - 0.5, x_max + 0.5
    y_max = max(ys) * 1.1 if ys and max(ys) > 0 else 1.0

    def px(x: float) -> float:
        return left + (x - x_min) / (x_max - x_min) * plot_w

    def py(y: float) -> float:
        return top + plot_h - y / y_max * plot_h

    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
             f'viewBox="0 0 {width} {height}" role="img" aria-label="{html.escape(title)}">',
             f'<text x="{left}" y="14" font-weight="bold">{html.escape(title)}</text>',
             f'<rect x="{left}" y="{top}" width="{plot_w}" height="{plot_h}" fill="none" '
             'stroke="#999"/>']
    for k in range(5):
        y = y_max * k / 4
        parts.append(f'<line x1="{left}" x2="{left + plot_w}" y1="{py(y):.1f}" '
                     f'y2="{py(y):.1f}" stroke="#eee"/>')
        parts.append(f'<text x="{left - 4}" y="{py(y) + 4:.1f}" text-anchor="end">'
                     f'{y:.3g}</text>')
    for x, label in x_ticks:
        parts.append(f'<text x="{px(x):.1f}" y="{top + plot_h + 14}" text-anchor="middle">'
                     f'{html.escape(label)}</text>')
    parts.append(f'<text x="{left + plot_w / 2}" y="{height - 6}" text-anchor="middle">'
                 f'{html.escape(x_label)}</text>')
    parts.append(f'<text x="12" y="{top + plot_h / 2}" text-anchor="middle" '
                 f'transform="rotate(-90 12 {top + plot_h / 2})">{html.escape(y_label)}</text>')
    for k, s in enumerate(series):
        pts = [(px(x), py(y)) for x, y in s.points if y is not None]
        if len(pts) > 1:
            path = " ".join(f"{x:.1f},{y:.1f}" for x, y in pts)
            parts.append(f'<polyline points="{path}" fill="none" stroke="{s.color}" '
                         'stroke-width="2"/>')
        parts += [f'<circle cx="{x:.1f}" cy="{y:.1f}" r="3" fill="{s.color}"/>' for x, y in pts]
        ly = top + 10 + 16 * k
        parts.append(f'<line x1="{left + plot_w + 10}" x2="{left + plot_w + 28}" y1="{ly}" '
                     f'y2="{ly}" stroke="{s.color}" stroke-width="3"/>')
        parts.append(f'<text x="{left + plot_w + 32}" y="{ly + 4}">{html.escape(s.label)}</text>')
    parts.append("</svg>")
    return "\n".join(parts)


def per_frame_plots(splits: dict[str, dict], metric: str = "s2m_mm",
                    label: str = "D_s2m (mm)") -> str:
    """One SVG plot per split: ``metric`` of every method on every evaluated frame."""
    from scanimate.eval.surface import METHOD_LABELS, METHOD_ORDER

    plots = []
    for split, result in splits.items():
        frames = list(result.get("frames", []))
        methods = result.get("methods", {})
        names = [n for n in METHOD_ORDER if n in methods] + sorted(set(methods) -
                                                                   set(METHOD_ORDER))
        series = []
        for k, name in enumerate(names):
            per = methods[name].get("per_frame", {})
            color = METHOD_COLORS.get(name, FALLBACK_COLORS[k % len(FALLBACK_COLORS)])
            series.append(Series(METHOD_LABELS.get(name, name), color,
                                 [(i, per.get(fid, {}).get(metric)) for i, fid in
                                  enumerate(frames)]))
        step = max(1, len(frames) // 6)
        ticks = [(i, fid) for i, fid in enumerate(frames)][::step]
        plots.append(svg_line_plot(series, f"{split}: {label} per frame", "held-out frame",
                                   label, ticks))
    return "\n".join(plots)


def write_report_html(path: str | Path, title: str, intro: str, surface_md: str,
                      color_md: str, splits: dict[str, dict], animation_note: str,
                      pictures: Sequence[tuple[str, str]], videos: Sequence[tuple[str, str]],
                      viewer: dict | None, times: dict[str, float]) -> Path:
    """Write the report page.

    Args:
        path: the page to write (links are relative to its folder).
        title: the page's heading; intro: a paragraph of plain text.
        surface_md, color_md: the markdown tables of report.md (rendered here).
        splits: ``metrics.json``'s splits (for the per-frame plot).
        animation_note: a paragraph about the animation.
        pictures: (file, caption) of each picture; videos: (file, caption) of each MP4.
        viewer: {"index": "viewer/index.html", "glb": "viewer/avatar.glb", "serve": the
            command that serves it, "screenshots": [(file, caption)]} or None.
        times: step -> wall seconds.
    """
    esc = html.escape
    body = [f"<h1>{esc(title)}</h1>", f"<p>{esc(intro.replace('`', ''))}</p>",
            "<h2>Surface error against ground truth (lower is better)</h2>",
            '<p class="note">D_s2m and Chamfer in mm, D_n = mean (1 - cos) of normals; '
            "baselines scored by the same code on the same frames.</p>",
            markdown_table_to_html(surface_md), per_frame_plots(splits),
            "<h2>Colour error against ground truth</h2>",
            '<p class="note">mean absolute RGB difference, colours in [0, 1]</p>',
            markdown_table_to_html(color_md)]
    if viewer:
        body += ["<h2>Interactive viewer</h2>",
                 f'<p>The rigged avatar: <a href="{esc(viewer["glb"])}">{esc(viewer["glb"])}'
                 "</a> (GLB: Blender, game engines, the web). The viewer: "
                 f'<a href="{esc(viewer["index"])}">{esc(viewer["index"])}</a>. It needs a '
                 "local web server (browsers do not run modules from file:// pages): "
                 f"<code>{esc(viewer.get('serve', 'scanimate view viewer'))}</code>, or "
                 "serve this folder and the frame below shows it.</p>",
                 f'<iframe src="{esc(viewer["index"])}" title="viewer" loading="lazy"></iframe>']
        for file, caption in viewer.get("screenshots", []):
            body.append(f'<figure><img src="{esc(file)}" width="300" alt="{esc(caption)}">'
                        f"<figcaption>{esc(caption)}</figcaption></figure>")
    body += ["<h2>Animation</h2>", f"<p>{esc(animation_note)}</p>"]
    for file, caption in videos:
        body.append(f'<figure><video src="{esc(file)}" controls loop muted playsinline '
                    f'preload="metadata"></video><figcaption>{esc(caption)}</figcaption>'
                    "</figure>")
    body.append("<h2>Pictures</h2>")
    for file, caption in pictures:
        body.append(f'<figure><img src="{esc(file)}" alt="{esc(caption)}">'
                    f"<figcaption>{esc(caption)}</figcaption></figure>")
    rows = "".join(f'<tr><td>{esc(k)}</td><td class="num">{v:.1f}</td></tr>'
                   for k, v in times.items())
    body += ["<h2>Wall time per step (s)</h2>",
             f"<table><tr><th>step</th><th>seconds</th></tr>{rows}</table>"]
    page = ('<!doctype html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>{esc(title)}</title><style>{STYLE}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")
    atomic_write_text(path, page)
    return Path(path)
