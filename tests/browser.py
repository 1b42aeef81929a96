"""The browser tests' harness: Debian's chromium driven by Playwright, pages that may load
nothing from another origin, screenshots that land in the docs.

Used by the cloud dashboard's tests (``tests/cloud/dashboard/test_browser.py``) and the edge
live view's (``tests/edge/service/test_live_browser.py``). Skipped where chromium or
Playwright is missing, unless ``HRC_REQUIRE_CHROMIUM=1`` (CI), where that fails instead.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip
#: A screenshot larger than this is a sign of a page gone wrong (or a PNG that bloats the repo).
MAX_SHOT_BYTES = 250_000


def require_playwright() -> Callable:
    """``sync_playwright``, or skip (fail under ``HRC_REQUIRE_CHROMIUM=1``) without it."""
    required = os.environ.get("HRC_REQUIRE_CHROMIUM") == "1"
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        if required:
            raise
        pytest.skip("playwright is not installed (pip install -e '.[dev]')")
    if not Path(CHROMIUM).exists():
        if required:
            pytest.fail(f"{CHROMIUM} missing (apt-get install -y chromium) and required")
        pytest.skip(f"{CHROMIUM} missing (apt-get install -y chromium)")
    return sync_playwright


@contextmanager
def browsers(playwright, origin: str) -> Iterator[Callable]:
    """``open_page()`` opens a fresh browser (its own ``--user-data-dir``) and returns its
    page. Any request outside ``origin`` is refused and fails the test at the end (the page
    must work offline), as does any error a page's script raised."""
    contexts, foreign = [], []

    def open_page():
        context = playwright.chromium.launch_persistent_context(
            tempfile.mkdtemp(prefix="hrc-chromium-"), executable_path=CHROMIUM, headless=True,
            args=FLAGS, viewport={"width": 1100, "height": 760},
        )  # fmt: skip
        contexts.append(context)

        def route(r):
            if r.request.url.startswith(origin):
                r.continue_()
            else:
                foreign.append(r.request.url)
                r.abort()

        context.route("**/*", route)
        page = context.pages[0] if context.pages else context.new_page()
        page.errors = []
        page.on("pageerror", lambda exc: page.errors.append(str(exc)))
        return page

    yield open_page
    for context in contexts:
        pages = list(context.pages)
        context.close()
        for page in pages:
            assert page.errors == [], page.errors
    assert foreign == [], f"the page asked for something outside {origin}: {foreign}"


def screenshot(page, path: Path) -> None:
    """The whole page; PNG, or JPEG (quality 80) for a ``.jpg`` path: pages full of camera
    pictures stay small that way."""
    path.parent.mkdir(parents=True, exist_ok=True)
    quality = {"quality": 80} if path.suffix == ".jpg" else {}
    page.screenshot(path=str(path), full_page=True, **quality)


def write_screenshots(doc: Path, section: str, shots: Path, captions: dict[str, str]) -> None:
    """Rewrite the part of ``doc`` between ``<!-- {section}: begin -->`` and ``<!-- {section}:
    end -->`` with the screenshots of ``captions`` (stem -> caption) found in ``shots``, so
    the docs show the pages as this run saw them (``.png`` or ``.jpg``). Skips when the run
    wrote none."""
    found = sorted(s for stem in captions for s in shots.glob(f"{stem}.*") if s.stem == stem)
    if not found:
        pytest.skip("no screenshots were written in this run")
    folder = shots.relative_to(doc.parent).as_posix()
    lines = [
        f"### {s.stem}\n\n{captions[s.stem]}\n\n![{s.stem}]({folder}/{s.name})\n" for s in found
    ]
    text = doc.read_text(encoding="utf-8")
    start, end = f"<!-- {section}: begin -->", f"<!-- {section}: end -->"
    head, marked, rest = text.partition(start)
    assert marked, f"{doc} has no {start} marker"
    _, _, tail = rest.partition(end)
    doc.write_text(f"{head}{start}\n\n" + "\n".join(lines) + f"\n{end}{tail}", encoding="utf-8")
    for s in found:
        size = s.stat().st_size
        assert size < MAX_SHOT_BYTES, f"{s.name} is {size} bytes; keep screenshots small"
