"""The viewer and report pages in a real headless Chromium (Playwright, file:// URL, offline).

Needs a Chromium binary (Debian: ``apt-get install chromium``, at /usr/bin/chromium, or set
CIPLAN_CHROMIUM); skipped with a reason otherwise. WebGL runs on Chromium's software
renderer (SwiftShader) with --disable-gpu; when a build refuses the automatic fallback,
--enable-unsafe-swiftshader is added (see ``_launch``).
"""

from __future__ import annotations

import io
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from synthetic import trot_plan

pytestmark = pytest.mark.browser

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync"]
MIN_SCENE_VARIANCE = 30.0  # grey levels²; a blank or single-colour scene is ~0


def _chromium() -> str | None:
    for candidate in (os.environ.get("CIPLAN_CHROMIUM"), "/usr/bin/chromium",
                      shutil.which("chromium"), shutil.which("chromium-browser")):
        if candidate and Path(candidate).is_file():
            return candidate
    return None


@pytest.fixture(scope="module")
def browser():
    executable = _chromium()
    if executable is None:
        pytest.skip("no Chromium binary (/usr/bin/chromium or $CIPLAN_CHROMIUM) on this machine")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    with sync_api.sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=executable, args=CHROMIUM_FLAGS)
        if not _has_webgl(launched):
            launched.close()
            launched = playwright.chromium.launch(
                executable_path=executable, args=CHROMIUM_FLAGS + ["--enable-unsafe-swiftshader"])
        yield launched
        launched.close()


def _has_webgl(browser) -> bool:
    page = browser.new_page()
    try:
        return page.evaluate("() => !!document.createElement('canvas').getContext('webgl')")
    finally:
        page.close()


class Watched:
    """A page that records console errors, page errors and any non-local request."""

    def __init__(self, browser):
        self.page = browser.new_page(viewport={"width": 1280, "height": 900})
        self.errors: list[str] = []
        self.outside: list[str] = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(f"page error: {e}"))
        self.page.route("**/*", self._route)

    def _route(self, route):
        url = route.request.url
        if url.startswith(("file:", "data:", "blob:", "about:")):
            route.continue_()
        else:
            self.outside.append(url)
            route.abort()

    def open(self, path: Path) -> None:
        self.page.goto(path.resolve().as_uri())
        self.page.wait_for_selector("#ciplan-viewer .gl-container canvas", timeout=30_000)
        self.page.wait_for_function(
            "() => { const gd = document.getElementById('ciplan-viewer');"
            " return gd && gd._fullLayout && gd._fullLayout.scene; }", timeout=30_000)
        time.sleep(0.5)  # let WebGL finish its first frame

    def scene_shot(self) -> np.ndarray:
        from PIL import Image

        canvas = self.page.locator("#ciplan-viewer .gl-container canvas").first
        box = canvas.bounding_box()
        assert box and box["width"] > 200 and box["height"] > 200, box
        png = canvas.screenshot()  # scrolls it into view; the WebGL area of the scene
        return np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float)

    def button_centre(self, label: str) -> tuple[float, float]:
        box = self.page.locator("g.updatemenu-button", has_text=label).first.bounding_box()
        assert box, f"no {label} button"
        return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2

    def settled_step(self, timeout: float = 30.0) -> int:
        """The slider position once it stops moving (the last frame may still be drawing)."""
        deadline = time.monotonic() + timeout
        step = self.slider_step()
        while time.monotonic() < deadline:
            time.sleep(0.5)
            now = self.slider_step()
            if now == step:
                return step
            step = now
        raise AssertionError("the animation did not stop after Pause")

    def slider_step(self) -> int:
        return self.page.evaluate(
            "() => document.getElementById('ciplan-viewer')._fullLayout.sliders[0].active")


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    from ciplan.viz.report import write_report
    from ciplan.viz.viewer import write_viewer_html

    folder = tmp_path_factory.mktemp("pages")
    plan = trot_plan()
    return {"viewer": write_viewer_html(plan, folder / "plan.html"),
            "report": write_report(plan, folder / "report.html")}


def test_viewer_renders_and_plays(browser, pages):
    watched = Watched(browser)
    watched.open(pages["viewer"])
    before = watched.scene_shot()
    assert before.var() > MIN_SCENE_VARIANCE, "the 3D scene looks blank"
    assert watched.slider_step() == 0
    robot_vertex = ("() => { const gd = document.getElementById('ciplan-viewer');"
                    " const robot = gd._fullData.find(t => t.name === 'robot');"
                    " return robot ? [robot.i.length, robot.x[0]] : null; }")
    drawn = watched.page.evaluate(robot_vertex)
    play, pause = (watched.button_centre(label) for label in ("Play", "Pause"))

    # real mouse clicks at the buttons' places: Playwright's actionability checks wait for
    # idle animation frames, which a software-rendered animation hardly leaves
    watched.page.mouse.click(*play)
    time.sleep(1.0)
    watched.page.mouse.click(*pause)
    paused_at = watched.settled_step()
    assert paused_at > 0, "the animation did not advance the time slider"
    after = watched.scene_shot()
    assert np.abs(after - before).mean() > 0.2, "the picture did not change while playing"
    if drawn is not None:  # the robot's meshes (robots extra): the frames moved its vertices
        faces, first_x = watched.page.evaluate(robot_vertex)
        assert faces == drawn[0] > 1000 and first_x != drawn[1], (drawn, faces, first_x)
    time.sleep(1.0)
    assert watched.slider_step() == paused_at, "pause did not stop the animation"

    assert watched.errors == [], watched.errors
    assert watched.outside == [], f"the page tried to reach the network: {watched.outside}"
    watched.page.close()


def test_report_page_renders(browser, pages):
    watched = Watched(browser)
    watched.open(pages["report"])
    assert watched.scene_shot().var() > MIN_SCENE_VARIANCE
    loaded = watched.page.evaluate(
        "() => Array.from(document.querySelectorAll('figure img'))"
        ".map(img => img.complete && img.naturalWidth > 0)")
    assert loaded and all(loaded), "a figure image did not load"
    assert watched.errors == [], watched.errors
    assert watched.outside == [], watched.outside
    watched.page.close()
