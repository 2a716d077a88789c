from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.loopback import start_serve_process
from tournament.plan import TournamentSpec

REPO = Path(__file__).resolve().parents[2]


def arena(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "arena_cli.main", *args],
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
    db = tmp / "server.sqlite3"
    proc, url = start_serve_process(db, tmp / "serve.log")
    try:
        yield ServerProcess(url, db)
    finally:
        proc.terminate()
        proc.wait(timeout=15)
