from __future__ import annotations

import re
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from server.tournament.plan import TournamentSpec

REPO = Path(__file__).resolve().parents[2]


def arena(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "server.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
    )


@pytest.fixture
def tiny_spec() -> TournamentSpec:
    # Two strikers x two keepers, 2 sets of 2 trials, short trials.
    return TournamentSpec(
        ("feint", "corner"), ("hag", "strategic"), 2, 2, seed=5, time_limit_s=10.0
    )


@dataclass
class ServerProcess:
    """``arena serve`` in a process of its own, as a user runs it for ``--via``."""

    http: str
    db: Path


@pytest.fixture(scope="session")
def arena_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    tmp = tmp_path_factory.mktemp("via")
    db, log = tmp / "server.sqlite3", tmp / "serve.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "server.cli", "serve", "--port", "0", "--db", str(db),
             "--no-exhibition", "--log-level", "warning"],
            cwd=REPO,
            stdout=out,
            stderr=subprocess.STDOUT,
        )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        url = None
        while url is None or not _answers(url):
            assert proc.poll() is None, f"arena serve exited: {log.read_text()}"
            assert time.monotonic() < deadline, f"arena serve did not start: {log.read_text()}"
            # "Shaping Arena server on http://127.0.0.1:PORT/ ..." once the port is bound
            found = re.search(r"(http://127\.0\.0\.1:\d+)/", log.read_text())
            url = found.group(1) if found else None
            time.sleep(0.05)
        yield ServerProcess(url, db)
    finally:
        proc.terminate()
        proc.wait(timeout=15)


def _answers(url: str) -> bool:
    try:
        return httpx.get(f"{url}/api/health", timeout=2).status_code == 200
    except httpx.HTTPError:
        return False
