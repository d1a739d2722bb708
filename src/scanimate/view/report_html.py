"""The per-frame error plots of the demo's ``report.html``: every method's error on every
held-out frame as an inline SVG line plot (no JavaScript, nothing fetched). The report itself is
a :class:`scanimate.utils.report.Report`, which carries the plots as HTML-only blocks."""

from __future__ import annotations

import html
from collections.abc import Sequence
from dataclasses import dataclass, field

METHOD_COLORS = {"ours": "#d62728", "global_encoding": "#9467bd", "rigged_scan": "#1f77b4",
                 "naked_body": "#7f7f7f"}
FALLBACK_COLORS = ("#2ca02c", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")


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
