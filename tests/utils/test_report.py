"""The report model and its two renderings (markdown, HTML)."""

from __future__ import annotations

import re

from scanimate.utils import report as R


def _report() -> R.Report:
    table = R.Table(["method", "D_s2m <mm>"], [["ours", "1.25"], ["a|b & <c>", "7.50"]],
                  [False, True])
    return R.Report("demo <report>", "test CPU, 2 CPU cores; torch on cpu",
                  [R.Paragraph("Trained with `fast` (see [the notes](notes.md)).")],
                  [R.Section("Surface", [R.Paragraph("lower is better", note=True), table,
                                       R.Html("<svg id='plot'></svg>")]),
                   R.Section("Media", [R.Image("a.png", "first <picture>", width=300),
                                     R.Video("clip.mp4", "the clip")])])


def test_markdown_rendering():
    md = R.to_markdown(_report())
    lines = md.splitlines()
    assert lines[0] == "# demo <report>" and "Machine: test CPU, 2 CPU cores" in md
    assert "| method | D_s2m <mm> |" in lines and "|---|---:|" in lines
    assert "| ours | 1.25 |" in lines
    assert "| a\\|b & <c> | 7.50 |" in lines  # a bar in a cell is escaped, not a column
    assert "## Surface" in lines and "![first <picture>](a.png)" in lines
    assert "[the clip](clip.mp4)" in md and "<svg" not in md  # HTML-only blocks are left out


def test_html_rendering_escapes():
    page = R.to_html(_report())
    assert page.startswith("<!doctype html>") and "<script" not in page
    assert "<title>demo &lt;report&gt;</title>" in page and "<h1>demo &lt;report&gt;</h1>" in page
    assert "<th>D_s2m &lt;mm&gt;</th>" in page and '<td class="num">1.25</td>' in page
    assert "<td>a|b &amp; &lt;c&gt;</td>" in page and '<td class="num">7.50</td>' in page
    assert "<td>ours</td>" in page
    assert "<code>fast</code>" in page and '<a href="notes.md">the notes</a>' in page
    assert '<p class="note">lower is better</p>' in page and "<svg id='plot'></svg>" in page
    assert '<img src="a.png" width="300" alt="first &lt;picture&gt;">' in page
    assert '<video src="clip.mp4"' in page
    assert "<c>" not in page and "<report>" not in page


def test_inline_markup_is_escaped_inside_code_and_links():
    assert R.inline_html("x < y `a<b>` [l<i>](t.html)") == (
        'x &lt; y <code>a&lt;b&gt;</code> <a href="t.html">l&lt;i&gt;</a>')


def test_parse_markdown_round_trip():
    text = "| a | b |\n|---|---:|\n| x<y | 1.5 |\n| z | 2 |\n\ninterp: 1 frame(s)"
    blocks = R.parse_markdown(text)
    assert len(blocks) == 2
    assert isinstance(blocks[0], R.Table) and isinstance(blocks[1], R.Paragraph)
    assert blocks[0].header == ["a", "b"] and blocks[0].numeric == [False, True]
    assert blocks[0].rows == [["x<y", "1.5"], ["z", "2"]]
    assert blocks[1].text == "interp: 1 frame(s)"
    again = R.to_markdown(R.Report("t", "m", blocks))
    assert "| a | b |\n|---|---:|\n| x<y | 1.5 |\n| z | 2 |" in again


def test_machine_line_names_the_machine():
    import os

    line = R.machine_line("cpu")
    assert R.cpu_model() in line and f"{os.cpu_count()} CPU cores" in line
    assert re.search(r"torch \S+ on cpu$", line), line
