"""Debian's headless Chromium for the browser tests (never a downloaded browser), and a page
wrapper that records what must stay clean: page errors, console errors, requests off-host."""

from __future__ import annotations

from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest

# Debian's Chromium and its headless flags: the lab benchmark's, one definition for both
from app.bench.bench_lab import CHROMIUM, CHROMIUM_ARGS  # noqa: F401
from lab_wait import wait_js, wait_until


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
