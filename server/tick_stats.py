"""Figures the server measures about itself: realtime tick lateness, connections."""

from __future__ import annotations

from collections import deque

import numpy as np


class TickStats:
    """Lateness of realtime ticks (seconds after their scheduled time), the newest 200 000."""

    def __init__(self, keep: int = 200_000) -> None:
        self._late: deque[float] = deque(maxlen=keep)
        self.connections = 0

    def lateness(self, seconds: float) -> None:
        self._late.append(seconds)

    def clear(self) -> None:
        self._late.clear()

    def summary(self) -> dict[str, float]:
        if not self._late:
            return {"ticks": 0}
        a = np.fromiter(self._late, dtype=float)
        p50, p99, p999 = np.percentile(a, [50, 99, 99.9])
        return {
            "ticks": float(a.size),
            "p50_ms": float(p50 * 1e3),
            "p99_ms": float(p99 * 1e3),
            "p999_ms": float(p999 * 1e3),
            "max_ms": float(a.max() * 1e3),
        }
