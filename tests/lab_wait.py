"""The tests' one way of waiting: poll until a condition holds, with a generous timeout.

No test bounds how long the code takes (speed figures belong to ``ctrnn-lab bench``); the
timeout only keeps a broken run from hanging, so it is long. Browser tests pass their page's
``wait_for_timeout`` as ``sleep``, so that Playwright keeps delivering events while they wait.
"""

from __future__ import annotations

import time
from typing import Callable

TIMEOUT_S = 180.0


def wait_until(predicate: Callable, timeout: float = TIMEOUT_S, what: str = "condition",
               every: float = 0.02, sleep: Callable[[float], None] = time.sleep,
               detail: Callable[[], str] | None = None):
    """The first truthy value of ``predicate()``, polled every ``every`` seconds; an
    ``AssertionError`` naming ``what`` (and ``detail()``) if none comes in ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            extra = f"; {detail()}" if detail is not None else ""
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}{extra}")
        sleep(every)


def wait_js(page, expression: str, what: str | None = None):
    """``wait_until`` a JavaScript expression is truthy in a Playwright ``page`` (an error in
    it, such as a plot not drawn yet, counts as not yet); Playwright delivers the page's
    events meanwhile."""
    probe = f"() => {{ try {{ return ({expression}) || null; }} catch (e) {{ return null; }} }}"
    return wait_until(lambda: page.evaluate(probe), what=what or expression,
                      sleep=lambda s: page.wait_for_timeout(1000 * s))
