"""Sets of trials between two in-process agents: the headless match.

``play_set(striker, keeper, trials, seed)`` resets both agents once (an agent
keeps what it learns across the trials of a set) and plays the trials with
seeds derived from the set's seed, so a set is a function of its seed and the
agents. ``play_trial`` is the single-trial loop: ``arena_core.tick.play_tick`` until
the referee gives the outcome; the server plays the same ticks, one at a time.
The players are ``arena_core.tick.Player`` (the interface, stated once there).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.tick import Player, play_tick
from arena_core.trace import Trace
from arena_core.trial import PenaltyTrial
from arena_core.types import Role, TrialConfig, TrialResult


def trial_seed(set_seed: int, index: int) -> int:
    """The seed of trial ``index`` of a set: stable, independent streams per trial."""
    return int(np.random.SeedSequence([set_seed, index]).generate_state(1, np.uint32)[0])


def agent_seed(set_seed: int, role: Role) -> int:
    tag = 1 if role is Role.STRIKER else 2
    return int(np.random.SeedSequence([set_seed, 1_000_003, tag]).generate_state(1, np.uint32)[0])


@dataclass(frozen=True, slots=True)
class PlayedTrial:
    result: TrialResult
    trace: Trace


def play_trial(
    striker: Player,
    keeper: Player,
    seed: int,
    index: int = 0,
    config: TrialConfig | None = None,
    geometry: FieldGeometry = DEFAULT_GEOMETRY,
    keep_annotations: bool = True,
) -> PlayedTrial:
    trial = PenaltyTrial(config, seed, index, geometry)
    striker.start_trial(index)
    keeper.start_trial(index)
    referee = trial.referee
    while referee.outcome is None:
        play_tick(trial, striker, keeper, keep_annotations=keep_annotations)
    outcome = trial.referee.outcome
    assert outcome is not None
    striker.end_trial(outcome)
    keeper.end_trial(outcome)
    return PlayedTrial(trial.result(), trial.trace)


def iter_set(
    striker: Player,
    keeper: Player,
    trials: int,
    seed: int,
    config: TrialConfig | None = None,
    geometry: FieldGeometry = DEFAULT_GEOMETRY,
    keep_annotations: bool = True,
) -> Iterator[PlayedTrial]:
    """Reset both agents for a new set, then yield each played trial as it ends."""
    striker.reset(geometry, Role.STRIKER, agent_seed(seed, Role.STRIKER))
    keeper.reset(geometry, Role.KEEPER, agent_seed(seed, Role.KEEPER))
    for i in range(trials):
        yield play_trial(
            striker, keeper, trial_seed(seed, i), i, config, geometry, keep_annotations
        )


def play_set(
    striker: Player,
    keeper: Player,
    trials: int,
    seed: int,
    config: TrialConfig | None = None,
    geometry: FieldGeometry = DEFAULT_GEOMETRY,
    on_trial: Callable[[PlayedTrial], None] | None = None,
) -> list[TrialResult]:
    results = []
    for played in iter_set(striker, keeper, trials, seed, config, geometry):
        if on_trial is not None:
            on_trial(played)
        results.append(played.result)
    return results
