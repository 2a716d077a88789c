"""What the server keeps in memory stays at its caps (docs/server.md, "Memory").

Issue 23's fuzz run: a lockstep match kept every trial's acknowledged write (its Task,
coroutine and Context) until it ended, 1000 of them in a 1000-trial match. The other
caps of that section: an ended match leaves memory after ``ended_match_linger_s``, the
per-address tables and the listing's cache stay at their sizes. And the operator's
memory probe (``ARENA_TRACEMALLOC``, server/heap_trace.py) on a real
``arena serve``: a report at ``SIGUSR1`` and one at shutdown.
"""

from __future__ import annotations

import asyncio
import signal
import time
from dataclasses import replace
from pathlib import Path

import httpx
import pytest

from server import heap_trace, match_listing
from server.access import LoginGuard
from server.connections import Watchers
from server.heap_trace import HeapTrace
from server.settings import ServerSettings
from server.tick_stats import ClientFaults
from tests.loopback import start_serve_process
from tests.server.conftest import TEST_SETTINGS, start_server

TRIALS = 12
AGENTS = {
    "striker": {"kind": "agent", "agent": "feint"},
    "keeper": {"kind": "agent", "agent": "hag"},
}


@pytest.mark.parametrize("worker", [True, False], ids=["worker", "on_loop"])
def test_a_match_keeps_only_the_writes_not_acknowledged_yet(tmp_path: Path, worker: bool) -> None:
    live = start_server(tmp_path / "arena.sqlite3", replace(TEST_SETTINGS, lockstep_worker=worker))
    try:
        m = live.create(trials=TRIALS, clock="lockstep", seed=3, time_limit_s=12.0, **AGENTS)
        match = live.hub.get(m["id"])
        assert match is not None
        end = time.monotonic() + 120
        while httpx.get(f"{live.http}/api/matches/{m['id']}").json()["status"] != "ended":
            assert time.monotonic() < end, "the match did not end"
            time.sleep(0.05)
        rows = httpx.get(f"{live.http}/api/matches/{m['id']}/trials").json()
        assert len(rows) == TRIALS  # every trial stored and acknowledged
        assert len(match.rules.results) == TRIALS
        # the last write's acknowledgement at most, not one a trial (12 before the cap)
        assert len(match._pending_records) <= 1
        assert all(f.done() for f in match._pending_records)
    finally:
        live.stop()


def _kept_here() -> list[bytes]:
    return [bytes(1000) + str(i).encode() for i in range(3000)]


def test_a_report_names_what_grew(tmp_path: Path) -> None:
    trace = HeapTrace(tmp_path / "heap.txt", frames=5)
    trace.start()
    try:
        first = trace.report("first")
        kept = _kept_here()  # about 3 MB kept between the two reports
        second = trace.report("second")
    finally:
        trace.stop()
    assert len(kept) == 3000
    assert "=== report 1 (first)" in first and "largest now" in first
    assert "since the first report" in second
    grew = second.split("grew most", 1)[1]
    top = grew.split("KiB", 1)[0]  # the first (biggest) growth's size
    assert float(top.split()[-1]) > 2900  # KiB
    assert "_kept_here" in grew.split("\n +")[0] or "test_memory_caps.py" in grew[:600]
    text = (tmp_path / "heap.txt").read_text()
    assert text == first + second
    for name in ("rss_kib", "rss_after_malloc_trim_kib", "python_blocks", "traced_kib"):
        assert f"\n{name} " in first


def test_bad_frames_setting_is_refused(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(heap_trace.ENV, str(tmp_path / "heap.txt"))
    monkeypatch.setenv(heap_trace.FRAMES_ENV, "many")
    with pytest.raises(ValueError, match="ARENA_TRACEMALLOC_FRAMES must be an integer"):
        HeapTrace.from_env()
    monkeypatch.setenv(heap_trace.FRAMES_ENV, "-1")
    with pytest.raises(ValueError, match="0 \\(no tracing\\) or more"):
        HeapTrace.from_env()
    monkeypatch.delenv(heap_trace.ENV)
    assert HeapTrace.from_env() is None


def test_arena_serve_reports_on_sigusr1_and_at_shutdown(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    out = tmp_path / "heap.txt"
    monkeypatch.setenv(heap_trace.ENV, str(out))
    monkeypatch.setenv(heap_trace.FRAMES_ENV, "0")  # the figures alone: cheap
    proc, url = start_serve_process(tmp_path / "arena.sqlite3", tmp_path / "serve.log")
    try:
        proc.send_signal(signal.SIGUSR1)
        end = time.monotonic() + 30
        while "=== report 1 (SIGUSR1)" not in out.read_text():
            assert time.monotonic() < end, (tmp_path / "serve.log").read_text()
            time.sleep(0.05)
        assert httpx.get(f"{url}/api/health", timeout=10).status_code == 200  # still serving
    finally:
        proc.terminate()
        proc.wait(30)
    text = out.read_text()
    assert "=== report 2 (shutdown)" in text
    assert "traced_kib" not in text  # frames 0: no tracing
    for name in ("rss_kib", "rss_after_malloc_trim_kib", "python_blocks", "pymalloc_arenas"):
        assert f"\n{name} " in text
    assert "Traceback" not in (tmp_path / "serve.log").read_text()


def test_an_ended_match_leaves_memory_after_its_linger(tmp_path: Path) -> None:
    settings = replace(TEST_SETTINGS, ended_match_linger_s=0.3)
    live = start_server(tmp_path / "arena.sqlite3", settings)
    try:
        m = live.create(trials=1, clock="lockstep", seed=1, time_limit_s=12.0, **AGENTS)
        assert live.hub.get(m["id"]) is not None
        end = time.monotonic() + 60
        while live.hub.get(m["id"]) is not None:  # ended, then gone after 0.3 s
            assert time.monotonic() < end, "the ended match stayed in memory"
            time.sleep(0.05)
        assert m["id"] not in live.hub.live
        info = httpx.get(f"{live.http}/api/matches/{m['id']}").json()  # from the records
        assert info["status"] == "ended" and len(info["results"]) == 1
    finally:
        live.stop()


def test_client_faults_remember_at_most_max_keys() -> None:
    faults = ClientFaults(interval_s=60.0, max_keys=8)
    for i in range(100):
        faults.report(f"10.0.0.{i}", "bad_json")
    assert len(faults._lines) <= 8
    assert faults.counts["bad_json"] == 100  # every fault counted, whatever is forgotten


def test_per_address_budgets_are_capped() -> None:
    watchers = Watchers(ClientFaults())
    s = ServerSettings()
    for i in range(Watchers.MAX_BUDGETS + 10):
        watchers.take(f"a{i}", 10, s)
    assert len(watchers.budgets) <= Watchers.MAX_BUDGETS
    guard = LoginGuard()
    for i in range(5000):
        guard.failed(f"b{i}")
    assert len(guard.failures) <= 4097


class _Rows:
    def match_row(self, match_id: str) -> dict[str, str]:
        return {"id": match_id, "status": "ended"}


class _Hub:
    records = _Rows()


def test_the_listing_keeps_at_most_max_cached_ended_matches(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(match_listing, "MAX_CACHED", 5)
    monkeypatch.setattr(match_listing, "_encode", lambda info: info.encode())
    listing = match_listing.MatchListing(lambda hub, row: row["id"])
    for i in range(20):
        assert listing._recorded(_Hub(), f"m{i}") == f"m{i}".encode()  # type: ignore[arg-type]
    assert list(listing._ended) == [f"m{i}" for i in range(15, 20)]  # the newest 5


def test_the_trimmer_trims_every_interval_until_cancelled() -> None:
    async def run() -> int:
        before = heap_trace.TRIMS.count
        task = asyncio.get_running_loop().create_task(heap_trace.trim_every(0.02))
        end = time.monotonic() + 30
        while heap_trace.TRIMS.count < before + 3:
            assert time.monotonic() < end, "no trims"
            await asyncio.sleep(0.01)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        return heap_trace.TRIMS.count - before

    assert asyncio.run(run()) >= 3
    assert heap_trace.TRIMS.max_s >= 0.0


def test_the_server_trims_at_its_setting(tmp_path: Path) -> None:
    before = heap_trace.TRIMS.count
    settings = replace(TEST_SETTINGS, malloc_trim_every_s=0.05)
    live = start_server(tmp_path / "arena.sqlite3", settings)
    try:
        end = time.monotonic() + 30
        while heap_trace.TRIMS.count < before + 2:  # the server runs in this process
            assert time.monotonic() < end, "the server did not trim"
            time.sleep(0.02)
    finally:
        live.stop()
