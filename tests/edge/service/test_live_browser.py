"""The edge's live view in a real browser (Debian's chromium, driven by Playwright): a real
``hrc edge --live`` process on the exported tiny networks, a real source (``hrc sim
synthetic``: a camera and a robot) publishing over zenoh on loopback, the cloud a real HTTP
stub. The page shows the frame with the skeleton the edge drew, the crops, Algorithm 1's
picks, the labels and the robot's telemetry; it shows stale when the source stops and
unknown when the edge goes away. The screenshot lands in docs/dashboard.md beside the cloud
dashboard's.

The synthetic cell is the source on purpose: its operator is drawn, so the screenshot in the
repository shows nobody's image (the NTU clip must not be copied into the repository).
Skipped where chromium or Playwright is missing, unless HRC_REQUIRE_CHROMIUM=1 (CI).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import pytest

from edge.inference.manifest import load_manifest
from edge.inference.shapes import FusionShape
from edge.processes import Child
from tests.browser import browsers, require_playwright, screenshot, write_screenshots
from tests.edge.support.cloud_stub import CloudStub
from tests.edge.support.onnx_models import model_path
from tests.integration.conftest import HRC, clean_env, free_port

REPO = Path(__file__).resolve().parents[3]
SHOTS = REPO / "docs" / "dashboard"
DOC = REPO / "docs" / "dashboard.md"
CELL = "cell-1"

#: At the next picture the page shows, counts the red joint dots the edge drew at the joints
#: the state names for it, in the browser's own copy (a canvas of the <img>, same origin, so
#: readable). The page's own load handler runs first and names the joints of that picture.
_RED_JOINTS = """img => new Promise(resolve => img.addEventListener("load", () => {
  const canvas = document.createElement("canvas");
  canvas.width = img.naturalWidth; canvas.height = img.naturalHeight;
  const ctx = canvas.getContext("2d");
  ctx.drawImage(img, 0, 0);
  let joints = 0, red = 0;
  for (const body of img.liveSkeletons || []) {
    for (const j of body) {
      if (!j) continue;
      const x = Math.round(j[0]), y = Math.round(j[1]);
      if (x < 0 || y < 0 || x >= canvas.width || y >= canvas.height) continue;
      const [r, g, b] = ctx.getImageData(x, y, 1, 1).data;
      joints += 1;
      if (r > 150 && g < 110 && b < 110) red += 1;
    }
  }
  resolve({joints, red, width: img.naturalWidth});
}, {once: true}))"""


class LiveCell:
    """``hrc edge --live`` and ``hrc sim synthetic`` as children, on free ports."""

    def __init__(self, directory: Path, models: Path) -> None:
        self.cloud = CloudStub()
        #: N and N_s of the networks: what Algorithm 1 picks at each tick
        self.fusion = FusionShape.of(load_manifest(model_path(models, "fusion")))
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.edge = Child(
            "edge",
            [*HRC, "edge", "--models", str(models), "--cloud-url", self.cloud.url,
             "--zenoh-listen", endpoint, "--spool", str(directory / "spool"),
             "--http-port", "0", "--edge-id", "live-edge", "--cell", CELL, "--live",
             "--allow-untrained"],
            directory,
            clean_env(HRC_CLOUD_TOKEN=self.cloud.token, HRC_ORT_THREADS="1"),
        )  # fmt: skip
        self.url = self.edge.wait_for("HRC_EDGE_LIVE", 90)
        self.origin = self.url.removesuffix("/live/")
        self.source = Child(
            "synthetic",
            [*HRC, "sim", "synthetic", "--cell", CELL, "--camera", "cam", "--robot", "panda",
             "--zenoh-connect", endpoint, "--realtime", "--wait-subscribers", "20"],
            directory,
            clean_env(),
        )  # fmt: skip

    def stop(self) -> None:
        self.source.stop()
        self.edge.stop()
        self.cloud.stop()


@pytest.fixture(scope="module")
def cell(tmp_path_factory, exported_models) -> Iterator[LiveCell]:
    require_playwright()
    running = LiveCell(tmp_path_factory.mktemp("live"), exported_models["tiny"])
    yield running
    running.stop()


@pytest.fixture(scope="module")
def playwright():
    with require_playwright()() as p:
        yield p


@pytest.fixture
def new_page(playwright, cell):
    with browsers(playwright, cell.origin) as open_page:
        yield open_page


def test_the_live_view_shows_the_frame_with_its_skeleton_the_picks_labels_and_telemetry(
    cell, new_page
):
    from playwright.sync_api import expect

    page = new_page()
    page.goto(cell.url)
    page.wait_for_selector("body[data-ready=true]")
    camera = page.locator(f'.camera[data-cell="{CELL}"][data-camera="cam"]')
    expect(camera.locator(".badge")).to_have_text("LIVE", timeout=30_000)
    frame = camera.locator("img.frame")
    expect(frame).to_have_attribute("data-seq", re.compile(r"\d+"), timeout=30_000)
    drawn = frame.evaluate(_RED_JOINTS)
    assert drawn["joints"] >= 10, drawn  # the operator is in view with its joints
    assert drawn["red"] >= 0.8 * drawn["joints"], drawn  # ... and drawn where the state says
    # Algorithm 1's picks of the tick, the crops the fusion net got, and the labels
    expect(camera.locator("img.strip")).to_have_attribute(
        "data-shown", re.compile("/live/image/strip")
    )
    expect(camera.locator("img.crop")).to_have_attribute(
        "data-shown", re.compile("/live/image/crop")
    )
    n, ns = cell.fusion.frames, cell.fusion.skeleton_frames
    expect(camera.locator(".algorithm h4").first).to_contain_text(f": {n} of ")
    expect(camera.locator(".algorithm h4").first).to_contain_text(f", {ns} of ")
    expect(camera.locator(".algorithm rect.picked")).to_have_count(n + ns)
    expect(camera.locator(".probs.action .row")).to_have_count(5)
    expect(camera.locator(".probs.action .row.top")).to_contain_text("%")
    expect(camera.locator(".probs.safety .row")).to_have_count(5)
    robot = page.locator(f'.robot[data-cell="{CELL}"][data-robot="panda"]')
    expect(robot.locator(".badge")).to_have_text("LIVE", timeout=30_000)
    expect(robot.locator("polygon.joint")).to_have_count(7)
    expect(robot.locator("rect.decision").first).to_be_attached()
    expect(robot.locator(".probs.contact .row")).to_have_count(5)
    page.wait_for_timeout(600)  # one more refresh, so the picture and the text agree
    screenshot(page, SHOTS / "live.jpg")


def test_the_view_shows_stale_when_the_source_stops_and_unknown_when_the_edge_goes(cell, new_page):
    from playwright.sync_api import expect

    page = new_page()
    page.goto(cell.url)
    camera = page.locator('.camera[data-camera="cam"]')
    expect(camera.locator(".badge")).to_have_text("LIVE", timeout=30_000)
    cell.source.stop()
    expect(camera.locator(".badge")).to_contain_text("STALE: no frame for", timeout=10_000)
    expect(camera).to_have_class("card camera stale")
    robot = page.locator('.robot[data-robot="panda"]')
    expect(robot.locator(".badge")).to_contain_text("STALE", timeout=10_000)
    cell.edge.stop()
    expect(page.locator("#connection")).to_contain_text(
        "Connection to the edge lost", timeout=10_000
    )
    expect(camera.locator(".badge")).to_have_text("UNKNOWN")


def test_zz_the_docs_show_the_live_view_as_this_run_saw_it():
    """Runs last in this module: rewrites the live view's part of docs/dashboard.md."""
    captions = {
        "live": "The edge's live view (`hrc edge --live`, `/live` on the edge's HTTP port) on "
        "the synthetic cell: the newest frame with the skeleton the edge drew, the person crop, "
        "the frames Algorithm 1 picked at the last tick (crops, then the RGB and skeleton "
        "histories with the picks filled), the safety model's input, the labels with every "
        "class's confidence (untrained tiny networks: the numbers mean nothing), and the "
        "robot's tau_ext per joint with P2 eq. (1)'s thresholds and the contact decisions.",
    }
    write_screenshots(DOC, "live screenshots", SHOTS, captions)
