"""A played trial leaves no reference cycle: its pymunk field is freed at once.

The server makes full garbage collections rare (server/app.py), so cyclic garbage
waits minutes to be freed; pymunk's objects are all cycles (arena_core/field.py,
``release_field``), and a lockstep match of agents left 23 KB of them a trial.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator

import pytest

import arena_core.trial
from agents.registry import make_agent, names
from arena_core.rollout import iter_set
from arena_core.types import TrialConfig


@pytest.fixture
def no_collector() -> Iterator[None]:
    names()  # every agent module imported first (a slots dataclass leaves its first class)
    gc.collect()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


def _cycles_left_by_a_set() -> tuple[int, set[str]]:
    """Cyclic garbage after a set of feint against HAG, and the event kinds it saw."""
    kinds: set[str] = set()
    for played in iter_set(make_agent("feint"), make_agent("hag"), 6, 3, TrialConfig()):
        kinds |= {e.kind for e in played.trace.events}
    del played
    return gc.collect(), kinds


def test_a_played_trial_leaves_no_cycle(no_collector: None) -> None:
    left, kinds = _cycles_left_by_a_set()
    assert {"dive", "kick"} <= kinds  # the dive leg (a shape added mid-trial) was in play
    assert left == 0


def test_without_the_release_each_trial_left_its_field_behind(
    no_collector: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The control: the check above sees the cycles when nothing breaks them."""
    monkeypatch.setattr(arena_core.trial, "release_field", lambda bodies: None)
    left, _ = _cycles_left_by_a_set()
    assert left >= 6 * 100  # about 130 objects a trial's field
