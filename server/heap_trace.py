"""The operator's memory probe: ``ARENA_TRACEMALLOC=FILE arena serve ...``.

With the variable set, the server traces its Python allocations (``tracemalloc``,
``ARENA_TRACEMALLOC_FRAMES`` frames a traceback, 10 unless told; 0: no tracing,
the figures alone) from the start of its lifespan, and appends a report to FILE
at each ``SIGUSR1`` and at shutdown: the process's RSS, the RSS after
``malloc_trim(0)`` (what glibc gave back: free memory it held, not Python
objects), the blocks Python has allocated and the objects the collector tracks,
the memory tracemalloc traces, and the allocations that grew most, grouped by
traceback, against the first report and against the previous one. Growth in the
traced memory is Python objects someone keeps; RSS that grows while the traced
memory does not is the allocator's (or SQLite's page cache, or a C library's),
which tracemalloc does not see.

Tracing costs the server: every allocation is recorded (about twice the CPU, and
memory for the traces), so it is a tool for finding a leak, not for a server in a
study. Without the variable nothing is imported or started.
"""

from __future__ import annotations

import asyncio
import ctypes
import ctypes.util
import functools
import gc
import linecache
import logging
import os
import sys
import time
import tracemalloc
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import cast

ENV = "ARENA_TRACEMALLOC"
FRAMES_ENV = "ARENA_TRACEMALLOC_FRAMES"
TOP = 25  # tracebacks shown per comparison
LINES = 8  # frames shown per traceback, innermost last

log = logging.getLogger("arena.server")

_IGNORED = (
    tracemalloc.Filter(False, tracemalloc.__file__),
    tracemalloc.Filter(False, linecache.__file__),  # the reports' own source lines
    tracemalloc.Filter(False, "<frozen importlib._bootstrap>"),
    tracemalloc.Filter(False, "<frozen importlib._bootstrap_external>"),
    tracemalloc.Filter(False, "<unknown>"),
)


def rss_kib() -> int:
    """This process's resident memory (``VmRSS``), KiB; 0 where /proc has none."""
    try:
        text = Path("/proc/self/status").read_text()
    except OSError:
        return 0
    for line in text.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


@functools.cache
def _libc_trim() -> Callable[[int], int] | None:
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        trim = ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError):
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return cast(Callable[[int], int], trim)


@dataclass
class Trims:
    """The periodic trims done (``Trimmer``) and what they took, in the thread that ran them."""

    count: int = 0
    total_s: float = 0.0
    max_s: float = 0.0


TRIMS = Trims()


def malloc_trim() -> bool:
    """glibc's ``malloc_trim(0)``: the free memory at the tops and in the holes of its arenas
    given back to the OS (ctypes lets the GIL go meanwhile). False where there is no glibc."""
    trim = _libc_trim()
    if trim is None:
        return False
    t0 = time.perf_counter()
    trim(0)
    took = time.perf_counter() - t0
    TRIMS.count += 1
    TRIMS.total_s += took
    TRIMS.max_s = max(TRIMS.max_s, took)
    return True


# glibc keeps memory that was freed for the next allocations; a long run's churn (fuzzed
# frames up to 1 MiB, trials' traces) left it holding more and more (issue 23's fuzz run of
# 100 000 messages: the RSS +12.2 MiB from 20 000 to 100 000 without trims, +6.0 with one
# every 60 s; a trim 1.07 ms on average, 6.91 ms at most, load 5-8). Every
# ``malloc_trim_every_s`` (ServerSettings; 0: never), in a worker thread.
TRIM_EVERY_S = 60.0


async def trim_every(interval_s: float = TRIM_EVERY_S) -> None:
    """``malloc_trim(0)`` every ``interval_s`` in a worker thread, until cancelled (the app's
    lifespan runs it; server/app.py). Nothing where there is no glibc."""
    if _libc_trim() is None:
        return
    while True:
        await asyncio.sleep(interval_s)
        await asyncio.to_thread(malloc_trim)


_PYMALLOC = {
    "# arenas allocated current": "pymalloc_arenas",
    "# arenas highwater mark": "pymalloc_arenas_most",
    "# bytes in allocated blocks": "pymalloc_used_bytes",
    "# bytes in available blocks": "pymalloc_free_bytes",
    "# bytes lost to pool headers": "pymalloc_pool_headers",
}


def pymalloc_figures() -> list[str]:
    """Python's small-object allocator: its arenas (1 MiB each on 3.11: the memory it holds
    from the OS) and the bytes in used and free blocks (``sys._debugmallocstats``, which
    writes to the C stderr: read back through a temporary file). None while tracemalloc
    traces: its hooks replace pymalloc's functions, and Python then prints nothing."""
    import tempfile

    with tempfile.TemporaryFile(mode="w+") as tmp:
        sys.stderr.flush()
        saved = os.dup(2)
        try:
            os.dup2(tmp.fileno(), 2)
            sys._debugmallocstats()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read()
    out = []
    for line in text.splitlines():
        name, _, value = line.partition("=")
        key = _PYMALLOC.get(name.strip())
        if key is not None:
            out.append(f"{key} {value.strip().replace(',', '')}")
    return out


class HeapTrace:
    """Reports of the traced heap to ``path``, each compared with the first and the last."""

    def __init__(self, path: Path, frames: int = 10) -> None:
        if frames < 0:
            raise ValueError(f"{FRAMES_ENV} must be 0 (no tracing) or more, got {frames}")
        self.path = path
        self.frames = frames
        self.reports = 0
        self._first: tracemalloc.Snapshot | None = None
        self._types: Counter[str] | None = None  # objects by type at the first report
        self._last: tracemalloc.Snapshot | None = None

    @classmethod
    def from_env(cls) -> HeapTrace | None:
        """The probe ``ARENA_TRACEMALLOC`` asks for, started; None if it is not set."""
        where = os.environ.get(ENV)
        if not where:
            return None
        raw = os.environ.get(FRAMES_ENV, "10")
        try:
            frames = int(raw)
        except ValueError:
            raise ValueError(f"{FRAMES_ENV} must be an integer, got {raw!r}") from None
        trace = cls(Path(where), frames)
        trace.start()
        return trace

    def start(self) -> None:
        self.path.write_text("")  # a new file for each server
        if self.frames and not tracemalloc.is_tracing():
            tracemalloc.start(self.frames)
        what = "tracing allocations" if self.frames else "memory figures (no tracing)"
        log.warning("%s (%s=%s): reports on SIGUSR1", what, ENV, self.path)

    def stop(self) -> None:
        if self.frames:
            tracemalloc.stop()

    def report(self, label: str = "SIGUSR1") -> str:
        """One report appended to the file (and returned): figures and the biggest growths."""
        t0 = time.monotonic()
        gc.collect()  # what only the cycle collector frees is not counted as kept
        rss_before = rss_kib()
        trimmed = malloc_trim()
        rss_after = rss_kib()
        self.reports += 1
        out = [
            f"=== report {self.reports} ({label}) at {time.strftime('%Y-%m-%d %H:%M:%S')}",
            f"rss_kib {rss_before}",
            f"rss_after_malloc_trim_kib {rss_after if trimmed else 'n/a'}",
            f"periodic_trims {TRIMS.count} (longest {TRIMS.max_s * 1e3:.2f} ms, "
            f"mean {TRIMS.total_s / max(1, TRIMS.count) * 1e3:.2f} ms; the reports' own included)",
            f"python_blocks {sys.getallocatedblocks()}",
            *pymalloc_figures(),
        ]
        types = Counter(type(o).__qualname__ for o in gc.get_objects())
        out.append(f"gc_objects {sum(types.values())}")
        if self._types is None:
            self._types = types
        else:
            grew = Counter(types)
            grew.subtract(self._types)
            top = ", ".join(f"{t} {n:+d}" for t, n in grew.most_common(12) if n > 0)
            out.append(f"gc_objects grown since the first report: {top or 'none'}")
        if self.frames:
            snap = tracemalloc.take_snapshot().filter_traces(_IGNORED)
            traced, peak = tracemalloc.get_traced_memory()
            out += [f"traced_kib {traced // 1024} (peak {peak // 1024})"]
            out += [f"traces {len(snap.traces)}"]
            if self._first is None:
                self._first = snap
                out.append("the first report: the later ones are compared with it")
                out += self._top(snap.statistics("traceback"), "size", "largest now")
            else:
                out += self._diff(snap, self._first, "since the first report")
                if self._last is not None and self._last is not self._first:
                    out += self._diff(snap, self._last, "since the previous report")
            self._last = snap
        out.insert(1, f"report_s {time.monotonic() - t0:.2f} (the loop waited this long)")
        text = "\n".join(out) + "\n\n"
        with self.path.open("a") as f:
            f.write(text)
        return text

    def _diff(self, snap: tracemalloc.Snapshot, old: tracemalloc.Snapshot, what: str) -> list[str]:
        stats = snap.compare_to(old, "traceback")
        grew = sum(s.size_diff for s in stats)
        blocks = sum(s.count_diff for s in stats)
        head = f"--- {what}: {grew / 1024:+.1f} KiB traced, {blocks:+d} blocks"
        return [head, *self._top(stats, "size_diff", "grew most")]

    def _top(
        self,
        stats: Sequence[tracemalloc.Statistic | tracemalloc.StatisticDiff],
        key: str,
        what: str,
    ) -> list[str]:
        out = [f"--- {what} (top {TOP})"]
        ranked = sorted(stats, key=lambda s: getattr(s, key), reverse=True)[:TOP]
        for s in ranked:
            size = getattr(s, key)
            count = getattr(s, "count_diff", s.count)
            out.append(f"{size / 1024:+10.1f} KiB {count:+8d} blocks")
            out += [f"    {line.strip()}" for line in s.traceback.format(limit=LINES)]
        return out
