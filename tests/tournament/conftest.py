from __future__ import annotations

import subprocess
import sys
from pathlib import Path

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
