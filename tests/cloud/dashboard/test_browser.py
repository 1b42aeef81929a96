"""The dashboard in a real browser (Debian's chromium, driven by Playwright) against a real
``hrc cloud`` process: tiles follow danger and staleness, the CDM editor round-trips and
shows the API's error, a robot token stays inside its cell, sign-out works, and the page
loads nothing from anywhere but the cloud. Each view's screenshot is written to
docs/dashboard/ and listed in docs/dashboard.md, so the docs show the current pages.

Skipped where chromium or Playwright is missing, unless HRC_REQUIRE_CHROMIUM=1 (CI); the
harness is ``tests/browser.py``.
"""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest

from tests.browser import browsers, require_playwright, write_screenshots
from tests.browser import screenshot as save_screenshot
from tests.cloud.conftest import auth, model_refs, prediction
from tests.cloud.dashboard.conftest import ADMIN, EDGE, ROBOT_1, VIEWER, write_tokens

REPO = Path(__file__).resolve().parents[3]
SHOTS = REPO / "docs" / "dashboard"
DOC = REPO / "docs" / "dashboard.md"
STALE_AFTER = 1.5


class CloudProcess:
    """``hrc cloud`` as a child on a free port; its log is kept in ``directory``."""

    def __init__(self, directory: Path) -> None:
        cells = directory / "cells.json"
        default = {"tool_storage": {"x": 0, "y": 0, "theta": 0},
                   "handover": {"x": 1.5, "y": 0, "theta": 0}, "follow_distance": 1.0}  # fmt: skip
        cells.write_text(json.dumps({"cells": {"assembly-4": default}}))
        env = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
        env.update(
            HRC_CLOUD_TOKENS_FILE=str(write_tokens(directory / "tokens.json")),
            HRC_DATABASE_URL=f"sqlite:///{directory / 'cloud.db'}",
            HRC_CLOUD_CELLS_FILE=str(cells),
            HRC_CLOUD_STALE_AFTER=str(STALE_AFTER),
            PYTHONUNBUFFERED="1",
        )
        self.log = open(directory / "cloud.log", "w")  # noqa: SIM115 (closed in stop)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "hrc", "cloud", "--port", "0"],
            env=env, stdout=subprocess.PIPE, stderr=self.log, text=True,
        )  # fmt: skip
        lines: queue.Queue[str] = queue.Queue()
        pump = threading.Thread(target=lambda: [lines.put(x) for x in self.proc.stdout])
        pump.daemon = True
        pump.start()
        deadline = time.monotonic() + 60
        while True:
            try:
                line = lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                self.stop()
                raise RuntimeError("hrc cloud did not print HRC_CLOUD_URL within 60 s") from None
            if line.startswith("HRC_CLOUD_URL="):
                self.url = line.strip().split("=", 1)[1]
                break
        self.edge = httpx.Client(base_url=self.url, headers=auth(EDGE), timeout=10)

    def post(self, *predictions: dict) -> None:
        r = self.edge.post("/v1/predictions", json={"predictions": list(predictions)})
        assert r.status_code == 200, r.text

    def feeding(self, make: Callable[[], list[dict]], every: float = 0.3) -> Feeder:
        """Post ``make()`` every ``every`` seconds until the ``with`` block ends, so that the
        cell stays fresh while a page is looked at."""
        return Feeder(self, make, every)

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()


class Feeder:
    def __init__(self, cloud: CloudProcess, make: Callable[[], list[dict]], every: float) -> None:
        self._stop = threading.Event()
        self._errors: list[str] = []

        def run() -> None:
            while not self._stop.is_set():
                try:
                    cloud.post(*make())
                except (AssertionError, httpx.HTTPError) as exc:
                    self._errors.append(str(exc))
                self._stop.wait(every)

        self._thread = threading.Thread(target=run, daemon=True)

    def __enter__(self) -> Feeder:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(10)
        assert self._errors == [], self._errors


@pytest.fixture(scope="module")
def cloud(tmp_path_factory) -> Iterator[CloudProcess]:
    require_playwright()
    process = CloudProcess(tmp_path_factory.mktemp("browser"))
    yield process
    process.stop()


@pytest.fixture(scope="module")
def playwright():
    with require_playwright()() as p:
        yield p


@pytest.fixture
def new_page(playwright, cloud) -> Iterator[Callable]:
    """Open a fresh browser, signed in with a token through the sign-in form. Any request to
    another origin fails the test: the page works offline."""
    with browsers(playwright, cloud.url) as open_browser:

        def open_page(token: str | None):
            page = open_browser()
            if token is not None:
                page.goto(cloud.url + "/dashboard/login")
                page.fill("#token", token)
                page.click("#signin-button")
                page.wait_for_url(cloud.url + "/dashboard/")
            return page

        yield open_page


def screenshot(page, name: str) -> None:
    save_screenshot(page, SHOTS / f"{name}.png")


def tile(page, cell: str):
    return page.locator(f'.tile[data-cell="{cell}"]')


def test_the_tile_turns_red_within_a_second_of_a_danger_instruction_and_stale_when_perception_stops(
    cloud, new_page
):
    from playwright.sync_api import expect

    page = new_page(ADMIN)
    calm = lambda: [  # noqa: E731
        prediction("cell-1", "cam-1", safety="passing", action="part_picking"),
        # an intentional touch while observed: caution (a camera's `fail` alone now stops)
        prediction("cell-2", "cam-1", safety="observation", contact="intentional_link5"),
    ]
    with cloud.feeding(calm):
        expect(tile(page, "cell-1")).to_have_attribute("data-state", "safe", timeout=10_000)
        expect(tile(page, "cell-2")).to_have_attribute("data-state", "caution")
        # A configured cell is claimed at start: a stale stop ("no perception since start").
        expect(tile(page, "assembly-4")).to_have_attribute("data-state", "stale")
        # cam-2's danger outweighs cam-1's passing while it is fresh (the most dangerous counts)
        cloud.post(prediction("cell-1", "cam-2", safety="dangerous_observation"))
        # The one timed check, as the issue asks: from the POST's reply to the red tile.
        expect(tile(page, "cell-1")).to_have_attribute("data-state", "danger", timeout=1_000)
        expect(tile(page, "cell-1")).to_contain_text("DANGER")
        expect(tile(page, "cell-1").locator(".command")).to_contain_text("stop")
        screenshot(page, "overview")
    # nobody posts any more: the cloud's stale stop arrives after stale_after
    expect(tile(page, "cell-1")).to_have_attribute("data-state", "stale", timeout=10_000)
    expect(tile(page, "cell-1")).to_contain_text("reason stale", timeout=10_000)
    expect(tile(page, "cell-1")).to_contain_text("STALE")
    screenshot(page, "overview-stale")


def test_a_cdm_edit_round_trips_and_an_invalid_one_shows_the_apis_error(cloud, new_page):
    paper = httpx.get(cloud.url + "/v1/cdm/rules", headers=auth(ADMIN)).json()["rules"]
    try:
        _edit_the_cdm(cloud, new_page)
    finally:  # the other tests expect the paper's table
        httpx.put(cloud.url + "/v1/cdm/rules", json={"rules": paper}, headers=auth(ADMIN))


def _edit_the_cdm(cloud, new_page) -> None:
    from playwright.sync_api import expect

    page = new_page(ADMIN)
    page.goto(cloud.url + "/dashboard/admin")
    page.wait_for_selector("body[data-ready=true]")
    cell = page.locator('#cdm input[data-contact="no_contact"][data-state="passing"]')
    cell.fill("caution")
    page.click("#cdm-save")
    expect(page.locator("#cdm-saved")).to_contain_text("Saved as version 2")
    api = httpx.get(cloud.url + "/v1/cdm/rules", headers=auth(ADMIN)).json()
    assert api["version"] == 2 and api["rules"]["no_contact"]["passing"] == "caution"
    v2 = page.locator('#cdm-versions li[data-version="2"]')
    expect(v2).to_contain_text("by alice")
    expect(v2).to_contain_text("no_contact × passing: safe → caution")
    expect(page.locator("#audit tbody tr").first).to_contain_text("alice")
    page.reload()
    page.wait_for_selector("body[data-ready=true]")
    expect(cell).to_have_value("caution")  # what the page shows is what was stored

    cell.fill("fast")
    page.click("#cdm-save")
    rules = {**api["rules"], "no_contact": {**api["rules"]["no_contact"], "passing": "fast"}}
    refused = httpx.put(cloud.url + "/v1/cdm/rules", json={"rules": rules}, headers=auth(ADMIN))
    assert refused.status_code == 422
    error = refused.json()["detail"][0]
    expect(page.locator("#cdm-error")).to_be_visible()
    expect(page.locator("#cdm-error")).to_contain_text(f"{'.'.join(error['loc'])}: {error['msg']}")
    expect(cell).to_have_class("invalid")
    assert httpx.get(cloud.url + "/v1/cdm/rules", headers=auth(ADMIN)).json()["version"] == 2
    screenshot(page, "admin")


def test_a_robot_token_cannot_open_another_cell_or_the_admin_pages(cloud, new_page):
    from playwright.sync_api import expect

    cloud.post(prediction("cell-2", "cam-1", safety="passing"))
    page = new_page(ROBOT_1)
    expect(page.locator(".tile")).to_have_count(1)
    expect(tile(page, "cell-1")).to_be_visible()
    expect(page.locator("header nav")).not_to_contain_text("Admin")
    response = page.goto(cloud.url + "/dashboard/cells/cell-2")
    assert response.status == 403
    expect(page.locator("#forbidden-reason")).to_contain_text("ur5-a may not open cell cell-2")
    screenshot(page, "forbidden")
    assert page.goto(cloud.url + "/dashboard/admin").status == 403
    assert page.request.get(cloud.url + "/dashboard/api/cells/cell-2").status == 403
    assert page.request.get(cloud.url + "/dashboard/api/admin/rules").status == 403
    assert page.goto(cloud.url + "/dashboard/cells/cell-1").status == 200


def test_the_cell_view_shows_cameras_contact_timeline_latency_and_edges_live(cloud, new_page):
    calm = lambda: [  # noqa: E731
        prediction("cell-3", "cam-1", safety="observation", action="bracket_fixing",
                   contact="no_contact", threshold=False,
                   models=model_refs("fusion", "safety", "contact")),
        prediction("cell-3", "cam-2", safety="passing", action="robot_guiding",
                   position=[1.0, 2.0, 0.9]),  # an older edge: no models
    ]  # fmt: skip
    with cloud.feeding(calm):
        page = _look_at_cell_3(cloud, new_page)
    # the feed has stopped: a danger now stays the newest decision until staleness
    cloud.post(prediction("cell-3", "cam-1", safety="interaction", contact="incidental_link5",
                          threshold=True))  # fmt: skip
    from playwright.sync_api import expect

    danger = page.locator('#timeline .segment[data-state="danger"]')
    expect(danger).to_have_count(1)
    danger.locator("summary").click()
    cause = danger.locator(".pred", has_text="incidental_link5").first
    expect(cause).to_contain_text("eq.(1) true")  # the prediction this stop rests on


def _look_at_cell_3(cloud, new_page):
    from playwright.sync_api import expect

    page = new_page(ADMIN)
    page.goto(cloud.url + "/dashboard/cells/cell-3")
    cam1 = page.locator('#cameras tr[data-camera="cam-1"]')
    expect(cam1.locator(".camera-state")).to_have_text("observation 80 %")
    expect(cam1.locator(".camera-action")).to_have_text("bracket_fixing 90 %")
    expect(page.locator('#contact dd[data-key="P2 eq. (1) detector"]')).to_have_text("quiet")
    expect(page.locator('#contact dd[data-key="classifier"]')).to_have_text("no_contact 70 %")
    expect(cam1).to_contain_text("safety edge-v1-fp32 5123456789ab")
    expect(page.locator('#cameras tr[data-camera="cam-2"]')).to_contain_text("models: unknown")
    expect(page.locator('#contact dd[data-key="contact model"]')).to_have_text(
        "edge-v1-fp32 c123456789ab"
    )
    expect(page.locator('#edges tr[data-edge="edge-1"]')).to_contain_text("cam-1, cam-2")
    expect(page.locator("#latency path.series-receive")).to_have_count(1)
    newest = page.locator("#timeline .segment").first
    expect(newest).to_have_attribute("data-state", "safe")
    screenshot(page, "cell")
    newest.locator("summary").click()
    expect(newest.locator(".pred").first).to_contain_text("@edge-1")
    return page


def _separation(level: str, speed: float, distance: float | None) -> dict:
    return {
        "level": level,
        "speed_scale": speed,
        "separation_m": distance,
        "protective_m": None if distance is None else 1.04,
        "closest": {"human_part": "hand_right", "robot_link": "panda_link6"},
        "reason": "separation",
    }


def test_the_cell_view_plots_separation_and_protective_distance_and_says_who_decided(
    cloud, new_page
):
    from playwright.sync_api import expect

    distances = iter([2.0, 1.8, 1.6, 1.5, 1.45, 1.4, 1.38, 1.36] * 50)

    def approach() -> list[dict]:
        d = next(distances)
        p = prediction("cell-5", "cam-1", safety="passing", action="part_picking")
        level, speed = ("safe", 1.0) if d >= 1.34 else ("caution", (d - 1.04) / 0.3)
        p["separation"] = _separation(level, speed, d)
        return [p]

    page = new_page(ADMIN)
    with cloud.feeding(approach, every=0.2):
        page.goto(cloud.url + "/dashboard/cells/cell-5")
        chart = page.locator("#separation-chart")
        expect(chart.locator("path.series-separation")).to_have_count(1, timeout=10_000)
        expect(chart.locator("path.series-protective")).to_have_count(1)
        expect(chart.locator("circle.dot.level-safe").first).to_be_visible()
        expect(page.locator('#separation dd[data-key="closest pair"]')).to_have_text(
            "hand_right ↔ panda_link6"
        )
        expect(page.locator('#separation dd[data-key="protective_m"]')).to_have_text("1.04 m")

    # passing predictions whose separation says danger: a stop the separation decided
    def close() -> list[dict]:
        p = prediction("cell-5", "cam-1", safety="passing", action="part_picking")
        p["separation"] = _separation("danger", 0.0, 0.3)
        return [p]

    with cloud.feeding(close, every=0.2):
        expect(tile(page, "cell-5")).to_have_attribute("data-state", "danger", timeout=5_000)
        expect(page.locator('#separation dd[data-key="decided by"]')).to_have_text(
            "the separation monitor"
        )
        expect(page.locator('#separation dd[data-key="separation_m"]')).to_have_text("0.30 m")
        expect(page.locator("#separation-chart circle.dot.level-danger").first).to_be_visible()
        expect(tile(page, "cell-5").locator(".separation")).to_have_text(
            "separation danger 0.30 m · decided by separation"
        )
        screenshot(page, "cell-separation")


def test_sign_in_sets_an_http_only_strict_cookie_and_sign_out_ends_the_session(cloud, new_page):
    from playwright.sync_api import expect

    page = new_page(None)
    page.goto(cloud.url + "/dashboard/login")
    page.fill("#token", "not-a-token")
    page.click("#signin-button")
    expect(page.locator("#signin-error")).to_contain_text("401")
    screenshot(page, "sign-in")
    page.fill("#token", VIEWER)
    page.click("#signin-button")
    page.wait_for_url(cloud.url + "/dashboard/")
    (cookie,) = page.context.cookies()
    assert cookie["name"] == "hrc_session" and cookie["httpOnly"] is True
    assert cookie["sameSite"] == "Strict" and cookie["path"] == "/dashboard"
    assert page.evaluate("document.cookie") == ""  # scripts cannot read it
    expect(page.locator("#who")).to_have_text("vera (viewer)")
    page.click("#sign-out")
    page.wait_for_url(cloud.url + "/dashboard/login")
    page.goto(cloud.url + "/dashboard/")
    assert page.url == cloud.url + "/dashboard/login"  # the session is gone


def test_zz_the_docs_list_every_screenshot_the_run_wrote():
    """Runs last in this module: rewrites the screenshots section of docs/dashboard.md."""
    captions = {
        "overview": "Cells overview: cell-1 red after a danger instruction, cell-2 caution "
        "(its camera reports fail), assembly-4 configured but silent (no data: stop).",
        "overview-stale": "The same cell once its perception stopped: the cloud's stale stop.",
        "cell": "One cell: cameras with confidences and age, contact and P2 eq. (1), the "
        "latency chart, the instruction timeline (click a segment for its instructions and the "
        "predictions each rests on), the edges.",
        "admin": "Admin: the CDM grid after an invalid edit (the API's error, the cell "
        "marked), versions with their diffs, the ID3 tree and its examples, the audit.",
        "cell-separation": "One cell whose edge sends its separation monitor's verdict: the "
        "verdict the decision used and who decided (here the separation: a stop while the "
        "safety network said passing), separation_m (solid, dots in the level's colour) and "
        "protective_m (dashed) over time.",
        "forbidden": "A robot token opening another cell: 403.",
        "sign-in": "Sign-in with a wrong token.",
    }
    write_screenshots(DOC, "screenshots", SHOTS, captions)
