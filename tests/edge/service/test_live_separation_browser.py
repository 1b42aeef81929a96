"""The live view draws the separation monitor in a real browser (Debian's chromium, driven by
Playwright): an in-process test edge (random test networks) fed a cell the monitor can
measure (``tests.edge.support.separation_cell``): the robot's capsules and the closest pair
over the calibrated frame, in the verdict's colour, and the verdict beside it. The
screenshot lands in docs/live.md.

Skipped where chromium or Playwright is missing, unless HRC_REQUIRE_CHROMIUM=1 (CI).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.browser import browsers, require_playwright, screenshot, write_screenshots
from tests.edge.support.cloud_stub import CloudStub
from tests.edge.support.runtime import Edge
from tests.edge.support.separation_cell import feeding_separation

REPO = Path(__file__).resolve().parents[3]
SHOTS = REPO / "docs" / "dashboard"
DOC = REPO / "docs" / "live.md"
_COLOURS = {"safe": "#2e7d32", "caution": "#f9a825", "danger": "#c62828"}


@pytest.fixture
def edge(tmp_path):
    require_playwright()
    cloud = CloudStub()
    e = Edge(tmp_path, cloud, live=True)
    yield e
    e.close()
    cloud.stop()


def test_the_frame_shows_the_robots_capsules_and_the_closest_pair(edge):
    from playwright.sync_api import expect

    with (
        require_playwright()() as playwright,
        browsers(playwright, edge.runtime.live_url.removesuffix("/live/")) as open_page,
        feeding_separation(edge),
    ):
        page = open_page()
        page.goto(edge.runtime.live_url)
        page.wait_for_selector("body[data-ready=true]")
        camera = page.locator('.camera[data-cell="cell-1"][data-camera="cam-1"]')
        overlay = camera.locator("svg.overlay")
        expect(overlay.locator("line.closest")).to_have_count(1, timeout=20_000)
        expect(overlay.locator("line.capsule").first).to_be_attached()
        capsules = overlay.locator("line.capsule").count()
        assert capsules >= 7
        level = camera.locator('dl.separation dd[data-key="separation"]')
        expect(level).to_contain_text("speed")
        name = level.inner_text().split(" ")[0].lower()
        assert overlay.locator("line.closest").get_attribute("stroke") == _COLOURS[name]
        expect(camera.locator('dl.separation dd[data-key="closest pair"]')).to_contain_text("↔")
        expect(camera.locator('dl.separation dd[data-key="separation_m"]')).to_contain_text(" m")
        expect(camera.locator("img.frame")).to_have_attribute("data-seq", re.compile(r"\d+"))
        page.wait_for_timeout(600)  # one more refresh, so the picture and the overlay agree
        screenshot(page, SHOTS / "live-separation.jpg")


def test_zz_the_docs_show_the_separation_overlay_as_this_run_saw_it():
    captions = {
        "live-separation": "The live view with the separation monitor: the Panda's capsules "
        "(projected through the camera's calibration) and the closest pair (dashed, from the "
        "person's point to the robot's) over the frame, in the verdict's colour, and the "
        "verdict beside the labels (test networks: the labels mean nothing).",
    }
    write_screenshots(DOC, "live separation screenshots", SHOTS, captions)
