"""Shared pieces of the web tests: a real trial trace, played in-process."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from agents.registry import make_agent
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.rollout import PlayedTrial, play_trial
from arena_core.types import Role
from tests.web.live import LiveServer, start_server


def played_trial(seed: int = 3) -> PlayedTrial:
    striker, keeper = make_agent("feint", Role.STRIKER), make_agent("hag", Role.KEEPER)
    striker.reset(DEFAULT_GEOMETRY, Role.STRIKER, 1)
    keeper.reset(DEFAULT_GEOMETRY, Role.KEEPER, 2)
    return play_trial(striker, keeper, seed=seed)


@pytest.fixture(scope="session")
def trial() -> PlayedTrial:
    return played_trial()


@pytest.fixture(scope="session")
def trace_json(trial: PlayedTrial) -> dict[str, Any]:
    return trial.trace.to_json()


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    s = start_server(tmp_path_factory.mktemp("arena") / "arena.sqlite3")
    yield s
    s.stop()
