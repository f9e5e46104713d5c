"""Debian's headless Chromium for the browser tests (never a downloaded browser), and a page
wrapper that records what must stay clean: page errors, console errors, requests off-host."""

from __future__ import annotations

import time
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest

# Debian's Chromium and its headless flags: the lab benchmark's, one definition for both
from app.bench.bench_lab import CHROMIUM, CHROMIUM_ARGS  # noqa: F401
from lab_wait import TIMEOUT_S, wait_js, wait_until

# a hand that finds another cell (or none) under the pointer moves again after this long
REMOVE_S = 2.0


def launch(playwright):
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing (the browser tests use Debian's chromium)")
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)


class WatchedPage:
    """A page (in a context of its own: a fresh browser profile) of the lab at ``url``."""

    def __init__(self, browser, url: str):
        self.url = url
        self.context = browser.new_context(viewport={"width": 1400, "height": 1100})
        self.page = self.context.new_page()
        self.api = httpx.Client(base_url=url, timeout=10)
        self.console, self.errors, self.requests = [], [], []
        self.page.on("console", lambda m: self.console.append((m.type, m.text)))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("request", lambda r: self.requests.append(r.url))

    def goto(self, url: str | None = None) -> "WatchedPage":
        self.page.goto(url or self.url + "/")
        wait_js(self.page, "document.querySelectorAll('#lib-table tbody tr').length > 0")
        return self

    def state(self) -> dict:
        return self.api.get("/api/state").json()

    def wait(self, predicate, what="condition"):
        """``lab_wait.wait_until`` with Playwright delivering the page's events meanwhile."""
        return wait_until(predicate, what=what,
                          sleep=lambda s: self.page.wait_for_timeout(1000 * s),
                          detail=lambda: f"page errors {self.errors[-5:]}, "
                                         f"console {self.console[-5:]}")

    def close(self) -> None:
        self.context.close()
        self.api.close()

    def assert_clean(self, expected_refusals: int = 0) -> None:
        """No page error; no console error but the ``expected_refusals`` 4xx answers the
        test provoked on purpose (Chromium logs each failed fetch as a console error)."""
        assert not self.errors, self.errors
        errors = [text for kind, text in self.console if kind == "error"]
        refused = [e for e in errors if "the server responded with a status of 4" in e]
        assert len(refused) == expected_refusals, errors
        assert len(errors) == len(refused), errors
        hosts = {urlsplit(u).hostname for u in self.requests
                 if not u.startswith(("data:", "blob:"))}
        assert hosts == {"127.0.0.1"}, hosts


def cell_pixel(page, kind: str, x: float, y: float) -> tuple[float, float]:
    """Page pixel of point (x, y) of the ``kind`` map (tn, bn), from plotly's own axis
    transforms, the map scrolled into view first."""
    page.locator(f"#{kind}-map").scroll_into_view_if_needed()
    px, py = page.evaluate(
        """([id, x, y]) => { const gd = document.getElementById(id);
             const xa = gd._fullLayout.xaxis, ya = gd._fullLayout.yaxis;
             const r = gd.getBoundingClientRect();
             return [r.left + xa._offset + xa.l2p(x), r.top + ya._offset + ya.l2p(y)]; }""",
        [f"{kind}-map", x, y])
    return px, py


_HOVERED = """([id, x, y]) => { const h = document.getElementById(id)._hoverdata;
  return !!(h && h.length && Math.abs(h[0].x - x) < 1e-6 && Math.abs(h[0].y - y) < 1e-6); }"""

_UNDER = """([id, px, py]) => { const gd = document.getElementById(id), h = gd._hoverdata;
  const e = document.elementFromPoint(px, py), r = gd.getBoundingClientRect();
  return {hovered: h && h.length ? [h[0].x, h[0].y] : null, rect: [r.left, r.top, r.width,
          r.height], under: e ? `${e.tagName}.${e.getAttribute("class") || ""}` : null,
          dragging: !!gd._dragging}; }"""


def hover_cell(page, kind: str, x: float, y: float, timeout: float = TIMEOUT_S):
    """Move the mouse onto map cell (x, y) as a hand does, until plotly hovers that cell (a
    click means the cell plotly last hovered); the pixel.

    Plotly hovers on a mouse move only: a redraw landing between the move and the hover (a
    relayout marking the cell clicked before, the page shifting) leaves the pointer still and
    the cell unhovered. So, as a hand would, the mouse moves again (a pixel off, then onto the
    cell as plotly now places it) every ``REMOVE_S`` seconds without the cell; what lay under
    the pointer is in the error if the cell is never hovered."""
    deadline = time.monotonic() + timeout
    moves = 0
    while True:
        px, py = cell_pixel(page, kind, x, y)
        if moves:
            page.mouse.move(px + 1, py)
        page.mouse.move(px, py)
        moves += 1
        again = time.monotonic() + REMOVE_S
        while time.monotonic() < again:
            if page.evaluate(_HOVERED, [f"{kind}-map", x, y]):
                return px, py
            page.wait_for_timeout(20)
        if time.monotonic() > deadline:
            seen = page.evaluate(_UNDER, [f"{kind}-map", px, py])
            raise AssertionError(f"timed out after {timeout:g} s ({moves} moves) waiting for "
                                 f"the {kind} map to hover cell ({x}, {y}) at pixel "
                                 f"({px:.1f}, {py:.1f}): {seen}")
