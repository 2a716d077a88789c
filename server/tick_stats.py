"""Figures the server measures about itself: realtime tick lateness, connections, faults."""

from __future__ import annotations

import logging
import time
from collections import Counter

import numpy as np

log = logging.getLogger("arena.clients")


class TickStats:
    """Lateness of realtime ticks (seconds after their scheduled time), the newest 200 000.

    Kept in a numpy ring, so that ``summary`` can run in a worker thread (``/api/stats``
    is anyone's to read): it copies the ring (a memcpy) and sorts the copy off the loop,
    where building an array from 200 000 floats and its percentiles took the loop 10-20 ms.
    """

    def __init__(self, keep: int = 200_000) -> None:
        self._late = np.zeros(keep, dtype=float)
        self._n = 0  # samples written since the last clear (the ring holds the newest)
        self.connections = 0

    def lateness(self, seconds: float) -> None:
        self._late[self._n % self._late.size] = seconds
        self._n += 1

    def clear(self) -> None:
        self._n = 0

    def summary(self) -> dict[str, float]:
        n = min(self._n, self._late.size)
        if n == 0:
            return {"ticks": 0}
        a = self._late[:n].copy()  # a tick written meanwhile may be in or out: either is fine
        p50, p99, p999 = np.percentile(a, [50, 99, 99.9])
        return {
            "ticks": float(a.size),
            "p50_ms": float(p50 * 1e3),
            "p99_ms": float(p99 * 1e3),
            "p999_ms": float(p999 * 1e3),
            "max_ms": float(a.max() * 1e3),
        }


class ClientFaults:
    """What clients did wrong, counted by reason, and logged without flooding the log.

    ``report(address, reason)`` counts one fault; the first of each (address,
    reason) is logged, and then at most one line per ``interval_s``, saying how
    many were not logged since. Never a traceback: a client's bad bytes are the
    client's fault, and one client could otherwise write the log at line rate.
    At most ``max_keys`` (address, reason) pairs are remembered.
    """

    def __init__(self, interval_s: float = 60.0, max_keys: int = 4096) -> None:
        self.interval_s = interval_s
        self.max_keys = max_keys
        self.counts: Counter[str] = Counter()
        self._lines: dict[tuple[str, str], list[float]] = {}  # -> [logged at, not logged since]
        self.lines_logged = 0

    def report(
        self, address: str, reason: str, detail: str = "", level: int = logging.WARNING
    ) -> None:
        self.counts[reason] += 1
        now = time.monotonic()
        key = (address, reason)
        seen = self._lines.get(key)
        if seen is not None and now - seen[0] < self.interval_s:
            seen[1] += 1
            return
        if seen is None and len(self._lines) >= self.max_keys:
            self._forget(now)
        more = f" ({int(seen[1])} more since the last line)" if seen is not None and seen[1] else ""
        log.log(level, "client %s: %s%s%s", address, reason, f": {detail}" if detail else "", more)
        self.lines_logged += 1
        self._lines[key] = [now, 0]

    def _forget(self, now: float) -> None:
        for key, (at, _) in list(self._lines.items()):
            if now - at >= self.interval_s:
                del self._lines[key]
        if len(self._lines) >= self.max_keys:
            self._lines.clear()

    def clear(self) -> None:
        self.counts.clear()

    def summary(self) -> dict[str, float]:
        """``fault_<reason>``: faults counted since start or the last reset."""
        return {f"fault_{reason}": float(n) for reason, n in sorted(self.counts.items())}
