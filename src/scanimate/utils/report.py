"""A report as data, rendered twice: to markdown and to a self-contained HTML page.

A :class:`Report` is a title, a line naming the machine it was made on, and sections of
blocks: paragraphs, tables, pictures, videos and HTML-only markup (an SVG plot, an embedded
page), which the markdown leaves out. Paragraph text is plain text with two pieces of markup
that both renderers understand: ```code``` spans and ``[label](target)`` links. The HTML page
has no JavaScript and fetches nothing; every piece of text in it is escaped.

This module imports neither torch nor any geometry library (:func:`machine_line` imports torch
when it is called).
"""

from __future__ import annotations

import html
import os
import platform
import re
from dataclasses import dataclass, field
from pathlib import Path

STYLE = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:auto;padding:0 1em;
color:#222;line-height:1.45}table{border-collapse:collapse;margin:.6em 0}
td,th{border:1px solid #ccc;padding:3px 8px}th{background:#f3f3f3}td.num{text-align:right;
font-variant-numeric:tabular-nums}img,video{max-width:100%}figure{display:inline-block;
margin:.4em}figcaption{font-size:90%;color:#555}iframe{width:100%;height:560px;
border:1px solid #ccc}code{background:#f4f4f4;padding:0 3px}.note{color:#555;font-size:90%}
svg text{font-size:11px;font-family:sans-serif}"""
"""The page's style sheet."""


@dataclass
class Paragraph:
    """A paragraph of plain text with ```code``` spans and ``[label](target)`` links."""

    text: str
    note: bool = False
    """A side note (smaller and grey in HTML; the same paragraph in markdown)."""


@dataclass
class Table:
    """A table of text cells: ``rows`` of ``len(header)`` cells each."""

    header: list[str]
    rows: list[list[str]]
    numeric: list[bool] = field(default_factory=list)
    """Per column, whether it is right-aligned (``---:`` in markdown); missing entries are
    False."""


@dataclass
class Image:
    """A picture, ``path`` relative to the report's folder."""

    path: str
    caption: str
    width: int | None = None
    """Width in pixels in HTML; None: the picture's own (at most the page's)."""


@dataclass
class Video:
    """A video file, ``path`` relative to the report's folder (a link in markdown)."""

    path: str
    caption: str


@dataclass
class Html:
    """Markup for the HTML page only (inserted as it is; the markdown leaves it out)."""

    markup: str


Block = Paragraph | Table | Image | Video | Html


@dataclass
class Section:
    """A titled part of the report."""

    title: str
    blocks: list[Block] = field(default_factory=list)


@dataclass
class Report:
    """Everything a report says; :func:`to_markdown` and :func:`to_html` render it."""

    title: str
    machine: str
    """What it ran on (:func:`machine_line`)."""
    intro: list[Block] = field(default_factory=list)
    sections: list[Section] = field(default_factory=list)


def parse_markdown(text: str) -> list[Block]:
    """The tables (``| a | b |`` rows with a ``|---|---:|`` rule after the header) and the
    other non-empty lines (one :class:`Paragraph` each) of a markdown fragment, in order."""
    blocks: list[Block] = []
    lines = [line.strip() for line in text.splitlines()]

    def cells(row: str) -> list[str]:
        return [c.strip() for c in row.strip("|").split("|")]

    i = 0
    while i < len(lines):
        line = lines[i]
        rule = lines[i + 1] if i + 1 < len(lines) else ""
        if line.startswith("|") and rule and set(rule) <= set("|-: ") and "-" in rule:
            table = Table(cells(line), [], [c.endswith(":") for c in cells(rule)])
            i += 2
            while i < len(lines) and lines[i].startswith("|"):
                table.rows.append(cells(lines[i]))
                i += 1
            blocks.append(table)
            continue
        if line:
            blocks.append(Paragraph(line))
        i += 1
    return blocks


# --- markdown ----------------------------------------------------------------------------

def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _md_block(block: Block) -> str | None:
    if isinstance(block, Paragraph):
        return block.text
    if isinstance(block, Table):
        right = block.numeric + [False] * (len(block.header) - len(block.numeric))
        lines = ["| " + " | ".join(_md_cell(c) for c in block.header) + " |",
                 "|" + "|".join("---:" if r else "---" for r in right[:len(block.header)])
                 + "|"]
        lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in block.rows]
        return "\n".join(lines)
    if isinstance(block, Image):
        return f"![{block.caption}]({block.path})"
    if isinstance(block, Video):
        return f"Video: [{block.caption}]({block.path})"
    return None  # Html: not in markdown


def to_markdown(report: Report) -> str:
    """The report as markdown: ``#`` title, the machine line, ``##`` sections."""
    parts = [f"# {report.title}", f"Machine: {report.machine}"]
    parts += [t for t in map(_md_block, report.intro) if t is not None]
    for section in report.sections:
        parts.append(f"## {section.title}")
        parts += [t for t in map(_md_block, section.blocks) if t is not None]
    return "\n\n".join(parts) + "\n"


# --- HTML --------------------------------------------------------------------------------

_INLINE = re.compile(r"`([^`]+)`|\[([^\]]+)\]\(([^)\s]+)\)")


def inline_html(text: str) -> str:
    """Plain text to HTML: escaped, with ```code``` spans and ``[label](target)`` links."""
    out, pos = [], 0
    for m in _INLINE.finditer(text):
        out.append(html.escape(text[pos:m.start()]))
        if m.group(1) is not None:
            out.append(f"<code>{html.escape(m.group(1))}</code>")
        else:
            out.append(f'<a href="{html.escape(m.group(3))}">{html.escape(m.group(2))}</a>')
        pos = m.end()
    out.append(html.escape(text[pos:]))
    return "".join(out)


def _html_block(block: Block) -> str:
    esc = html.escape
    if isinstance(block, Paragraph):
        cls = ' class="note"' if block.note else ""
        return f"<p{cls}>{inline_html(block.text)}</p>"
    if isinstance(block, Table):
        right = block.numeric + [False] * max(0, max(map(len, block.rows), default=0)
                                              - len(block.numeric))
        rows = ["<tr>" + "".join(f"<th>{esc(c)}</th>" for c in block.header) + "</tr>"]
        rows += ["<tr>" + "".join(f'<td class="num">{esc(c)}</td>' if right[k]
                                  else f"<td>{esc(c)}</td>" for k, c in enumerate(row))
                 + "</tr>" for row in block.rows]
        return "<table>" + "".join(rows) + "</table>"
    if isinstance(block, Image):
        width = f' width="{block.width}"' if block.width else ""
        return (f'<figure><img src="{esc(block.path)}"{width} alt="{esc(block.caption)}">'
                f"<figcaption>{esc(block.caption)}</figcaption></figure>")
    if isinstance(block, Video):
        return (f'<figure><video src="{esc(block.path)}" controls loop muted playsinline '
                f'preload="metadata"></video><figcaption>{esc(block.caption)}</figcaption>'
                "</figure>")
    return block.markup


def to_html(report: Report) -> str:
    """The report as one HTML page (inline style, no scripts)."""
    esc = html.escape
    body = [f"<h1>{esc(report.title)}</h1>",
            f'<p class="note">Machine: {esc(report.machine)}</p>']
    body += [_html_block(b) for b in report.intro]
    for section in report.sections:
        body.append(f"<h2>{esc(section.title)}</h2>")
        body += [_html_block(b) for b in section.blocks]
    return ('<!doctype html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>{esc(report.title)}</title><style>{STYLE}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")


# --- the machine -------------------------------------------------------------------------

def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` where there is one, else the platform's)."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Model", "Hardware") and value.strip():
                return " ".join(value.split())
    return platform.processor() or platform.machine() or "unknown CPU"


def machine_line(device: str = "auto") -> str:
    """One line on what a command ran on: the CPU model, its core count (and how many this
    process may use, where fewer), the torch device ``device`` resolves to and, on CUDA, the
    GPU's name."""
    import torch

    from scanimate.utils.device import resolve_device

    cores = os.cpu_count() or 0
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else cores
    cpu = f"{cpu_model()}, {cores} CPU cores"
    if 0 < usable < cores:
        cpu += f" ({usable} usable)"
    dev = resolve_device(device)
    where = f"torch {torch.__version__} on {dev}"
    if dev.type == "cuda":
        where += f" ({torch.cuda.get_device_name(dev)})"
    return f"{cpu}; {where}"
