"""Waiting on a condition that another thread or process makes true: the suite's one copy.

The deadline is generous, for a loaded machine; it bounds a hang, it is not what a test
checks (no test asserts how long something took: benchmarks print that).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def wait_for(
    cond: Callable[[], T | None],
    timeout_s: float = 30.0,
    what: str = "condition",
    interval_s: float = 0.05,
    alive: Callable[[], None] | None = None,
) -> T:
    """Poll ``cond`` until it returns something true, and return that.

    ``alive``, if given, runs before each poll and raises when the thing waited on died
    (a server process that exited), so the failure says so instead of timing out.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        if alive is not None:
            alive()
        got = cond()
        if got:
            return got
        assert time.monotonic() < deadline, f"timed out after {timeout_s} s waiting for {what}"
        time.sleep(interval_s)
