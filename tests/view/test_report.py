"""report.html is a real page: rendered tables, the per-frame error plot of every method,
pictures, H.264 videos that Chromium plays, the viewer embedded; screenshotted in Chromium."""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from scanimate.demo import write_report
from scanimate.render.raster import write_png
from scanimate.render.video import write_video
from scanimate.view.report_html import Series, svg_line_plot
from tests.view.browser import Browser, local_server, require_chromium
from tests.view.tiny import tiny_metrics, tiny_run, tiny_site


def test_line_plot():
    svg = svg_line_plot([Series("ours", "#f00", [(0, 1.0), (1, 2.0)]),
                         Series("base", "#00f", [(0, 3.0), (1, None)])], "t", "x", "y")
    assert svg.count("<polyline") == 1 and svg.count("<circle") == 3  # a gap stays a gap


@pytest.fixture(scope="module")
def demo_out(tiny_subject, tmp_path_factory):
    """A demo output folder made of the tiny run's real pieces."""
    root = tmp_path_factory.getbasetemp()
    run = tiny_run(tiny_subject, root)
    out = tmp_path_factory.mktemp("demo")
    shutil.copy(tiny_metrics(run, root), out / "metrics.json")
    (out / "subject").mkdir()
    shutil.copy(tiny_subject / "subject.json", out / "subject" / "subject.json")
    (out / "animation").mkdir()
    (out / "animation" / "motion.json").write_text(json.dumps(
        {"fps": 5.0, "frames": 3, "seconds_per_frame": 0.5, "resolution": 32}))
    rng = np.random.default_rng(0)
    for name in ("turntable.png", "interp.png", "extrap.png"):
        write_png(out / name, (rng.random((64, 48, 3)) * 255).astype(np.uint8))
    frames = [np.full((64, 96, 3), 40 * k, dtype=np.uint8) for k in range(4)]
    for name in ("animation.mp4", "interp.mp4", "extrap.mp4"):
        write_video(out / name, frames, fps=4)
    shutil.copytree(tiny_site(tiny_subject, root), out / "viewer")
    shot_dir = out / "viewer" / "screenshots"
    shot_dir.mkdir()
    write_png(shot_dir / "front.png", np.zeros((40, 30, 3), dtype=np.uint8))
    args = argparse.Namespace(preset="tiny", seed=0, train_preset="fast", motion="cmu_01_01",
                              motion_frames="0:240", stride=80)
    write_report(out, {"train": 10.0, "total": 20.0}, args)
    return out


def test_report_page_structure(demo_out):
    page = (demo_out / "report.html").read_text()
    assert "<pre>" not in page and "|---" not in page  # no raw markdown left
    assert page.count("<table>") >= 3  # surface, colour, timings
    metrics = json.loads((demo_out / "metrics.json").read_text())["splits"]
    assert page.count("<svg") == len(metrics)  # one per-frame plot per split
    methods = {m for s in metrics.values() for m in s["methods"]}
    assert page.count("<polyline") + page.count("<circle") >= len(methods)
    assert page.count("<video") == 3 and 'src="viewer/index.html"' in page
    assert 'href="viewer/avatar.glb"' in page and "viewer/screenshots/front.png" in page
    md = (demo_out / "report.md").read_text()
    assert "viewer/screenshots/front.png" in md and "scanimate view" in md


def test_videos_are_h264_yuv420p(demo_out):
    import imageio_ffmpeg

    proc = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i",
                           str(demo_out / "animation.mp4")], capture_output=True, text=True)
    stream = next(line for line in proc.stderr.splitlines() if "Video:" in line)
    assert re.search(r"Video: h264 .*yuv420p", stream), stream


def test_report_in_chromium(demo_out):
    require_chromium()
    with local_server(demo_out) as url, Browser((900, 1400)) as browser:
        browser.open(f"{url}report.html", wait_for_viewer=False)
        state = None
        for _ in range(100):  # the embedded viewer and the videos load on their own
            state = browser.script("""
                const frame = document.querySelector('iframe');
                const viewer = frame && frame.contentWindow;
                return {tables: document.querySelectorAll('table').length,
                        svgs: document.querySelectorAll('svg polyline, svg circle').length,
                        images: [...document.images].map(i => i.complete && i.naturalWidth),
                        videos: [...document.querySelectorAll('video')].map(
                            v => [v.readyState, v.videoWidth, v.error && v.error.code]),
                        viewer: Boolean(viewer && viewer.viewerReady),
                        viewerErrors: viewer && viewer.document.body ?
                            viewer.document.body.dataset.errors : null};""")
            if state["viewer"] and all(v[0] >= 1 for v in state["videos"]):
                break
            browser.script("return new Promise(r => setTimeout(() => r(1), 100));")
        assert state["tables"] >= 3 and state["svgs"] > 0
        assert all(state["images"]), state["images"]
        # Chromium decodes the H.264 videos (their size is known; no media error)
        assert all(v[1] == 96 and v[2] is None for v in state["videos"]), state["videos"]
        assert state["viewer"] and state["viewerErrors"] == "0"
        page = browser.open(f"{url}report.html", wait_for_viewer=False)
        browser.save(page, demo_out / "report_screenshot.png")
    assert page.image.shape[:2] == (1400, 900) and page.image.std() > 5
