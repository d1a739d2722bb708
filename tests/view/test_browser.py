"""The viewer in a real browser: headless Chromium (through chromedriver) loads the page from a
local server (127.0.0.1, stopped after the module), waits for the model and screenshots it at
two animation times and two camera angles, in the surface and error modes, and with a wrong
motion name. The screenshots are kept in the module's temporary folder.

Skipped with the reason when Chromium or chromedriver is not installed (``make install``
installs Debian's).
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from tests.view.browser import Browser, foreground, local_server, require_chromium
from tests.view.tiny import tiny_site

SIZE = (360, 480)


@pytest.fixture(scope="module")
def site(tiny_subject, tmp_path_factory):
    require_chromium()  # skip early, before any training, when there is no browser
    root = tmp_path_factory.mktemp("viewer")
    folder = root / "site"
    shutil.copytree(tiny_site(tiny_subject, tmp_path_factory.getbasetemp()), folder)
    broken = folder / "broken"  # the same page with a truncated model
    shutil.copytree(folder, broken, ignore=shutil.ignore_patterns("broken"))
    data = (broken / "avatar.glb").read_bytes()
    (broken / "avatar.glb").write_bytes(data[: len(data) // 2])
    with local_server(folder) as url, Browser(SIZE) as browser:
        yield url, root, browser


def _shot(site, name: str, query: str):
    url, root, browser = site
    page = browser.open(f"{url}index.html?ui=0&play=0&{query}")
    browser.save(page, root / f"{name}.png")
    assert page.ready is not None, f"the page never got ready ({page.errors})"
    assert not page.errors, page.errors
    assert page.image.shape == (SIZE[1], SIZE[0], 3)
    return page


def test_page_lists_everything(site):
    ready = _shot(site, "summary", "t=0").ready
    assert ready["bones"] == 24 and ready["vertexColors"] and ready["vertices"] > 200
    assert ready["clips"][:2] == ["cmu_01_01", "cmu_01_03"]
    assert any(c.startswith("interp_") for c in ready["clips"])
    assert any(c.startswith("extrap_") for c in ready["clips"])
    assert ready["surfaceFrames"] == 3 and ready["evalFrames"] == 2
    assert ready["errors"] == 0


def test_two_times_and_two_angles(site):
    front0 = _shot(site, "front_t0", "motion=cmu_01_01&t=0&yaw=0").image
    front1 = _shot(site, "front_t1", "motion=cmu_01_01&t=1.5&yaw=0").image
    side0 = _shot(site, "side_t0", "motion=cmu_01_01&t=0&yaw=90").image
    masks = [foreground(im) for im in (front0, front1, side0)]
    cover = [float(m.mean()) for m in masks]
    # the avatar fills a sensible part of the frame in every view (framed on its size)
    assert all(0.04 < c < 0.6 for c in cover), cover
    rows = np.flatnonzero(masks[0].any(1))
    assert rows[-1] - rows[0] > 0.5 * SIZE[1]
    # 1.5 s later the limbs are elsewhere: the silhouettes differ by a good share
    union = masks[0] | masks[1]
    assert (masks[0] ^ masks[1]).sum() > 0.1 * union.sum()
    # the side view is another silhouette, not the front one again
    assert (masks[0] ^ masks[2]).sum() > 0.1 * (masks[0] | masks[2]).sum()
    # the arms are where the difference is: in the T-pose of t=0 the silhouette is wide
    width = [np.flatnonzero(m.any(0)) for m in masks[:2]]
    assert width[0][-1] - width[0][0] > 1.3 * (width[1][-1] - width[1][0])


def test_surface_and_error_modes(site):
    avatar = _shot(site, "avatar_surface_pose", "motion=cmu_01_01 (surface frames)&t=0").image
    surface = _shot(site, "surface", "mode=surface&t=0").image
    error = _shot(site, "error", "mode=error&eval=0").image
    a, s, e = (foreground(im) for im in (avatar, surface, error))
    assert 0.04 < s.mean() < 0.6 and 0.04 < e.mean() < 0.6
    # the same pose, two surfaces: mostly overlapping, not identical
    assert (a & s).sum() > 0.5 * (a | s).sum()
    assert np.abs(avatar.astype(int) - surface.astype(int)).max(-1)[a | s].mean() > 2
    # error colours: the heat ramp (saturated blues to reds), not the avatar's colours
    px = error[e].astype(int)
    assert np.median(px.max(1) - px.min(1)) > 80


def test_errors_are_reported(site):
    url, _, browser = site
    page = browser.open(f"{url}index.html?ui=0&motion=no_such_motion")
    assert any("no animation named no_such_motion" in line for line in page.errors)
    # a broken model: the page never gets ready and says why
    page = browser.open(f"{url}broken/index.html?ui=0")
    assert page.ready is None
    assert any("avatar.glb" in line for line in page.errors), page.errors
