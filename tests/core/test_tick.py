"""The one tick path (arena_core/tick.py): the order of a tick, checked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from agents.base import Agent
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.rollout import play_trial
from arena_core.tick import Received, Tick, play_tick
from arena_core.trial import PenaltyTrial, TrialOver
from arena_core.types import NEUTRAL, Action, Observation, Pose
from tests.core.scenes import exact_config

KICK = Action(0.0, 0.0, 0.0, True, 0)
DIVE_LEFT = Action(0.0, 0.0, 0.0, False, 1)


class Logged(Agent):
    """A player that logs every call into a shared list, and annotates its tick."""

    def __init__(self, role: str, log: list[str], action: Action = NEUTRAL) -> None:
        super().__init__()
        self.side, self.log, self.action = role, log, action
        self.seen: list[Observation] = []

    def act(self, obs: Observation) -> Action:
        self.log.append(f"{self.side}.act@{obs.tick}")
        self.seen.append(obs)
        return self.action

    def annotation(self) -> dict[str, object] | None:
        self.log.append(f"{self.side}.annotation")
        return {"made_at": self.seen[-1].tick, "by": self.side}


def kick_scene() -> PenaltyTrial:
    """The striker right behind the ball (3.2, 0), facing it: a kick is in reach."""
    trial = PenaltyTrial(exact_config(), seed=1)
    g = DEFAULT_GEOMETRY
    trial.set_scene(striker=Pose(3.2 - (g.robot_radius + g.ball_radius + 0.05), 0.0, 0.0))
    return trial


def test_a_tick_observes_acts_annotates_then_steps_striker_first() -> None:
    trial = kick_scene()
    log: list[str] = []
    s, k = Logged("striker", log, KICK), Logged("keeper", log, DIVE_LEFT)
    so, ko = trial.observations()
    got = play_tick(trial, s, k)
    # act: the striker first, each on its own observation of tick 0; then the annotations
    assert log == ["striker.act@0", "keeper.act@0", "striker.annotation", "keeper.annotation"]
    assert s.seen == [so] and k.seen == [ko]
    # step: the striker's command (the kick) is applied before the keeper's (the dive)
    assert [(e.kind, e.tick) for e in got.events] == [("kick", 0), ("dive", 0)]
    assert got.events[0].detail == {"contact_t": trial.config.kick.windup_s}
    assert got.events == trial.trace.events
    assert (got.tick, trial.tick) == (0, 1)
    assert (got.striker_action, got.keeper_action) == (KICK, DIVE_LEFT)
    # the annotations land on the tick they were made, striker's first
    notes = [
        (0, "striker", {"made_at": 0, "by": "striker"}),
        (0, "keeper", {"made_at": 0, "by": "keeper"}),
    ]
    assert got.annotations == tuple(notes)
    assert trial.trace.annotations == notes


def test_the_annotation_of_each_tick_is_at_that_tick() -> None:
    trial = PenaltyTrial(seed=2)
    log: list[str] = []
    s, k = Logged("striker", log), Logged("keeper", log)
    for _ in range(3):
        play_tick(trial, s, k)
    ticks = [(t, role, d["made_at"]) for t, role, d in trial.trace.annotations]
    assert ticks == [(t, role, t) for t in range(3) for role in ("striker", "keeper")]


def test_received_annotations_keep_their_ticks_before_the_players() -> None:
    # A remote seat's annotations arrived during earlier ticks: recorded at their own
    # ticks, the striker's side first, each side's received before its player's own.
    trial = PenaltyTrial(seed=3)
    for _ in range(4):
        trial.step()
    log: list[str] = []
    keeper = Logged("keeper", log)
    received: tuple[Received, Received] = ([(2, {"a": 1}), (3, {"a": 2})], [(1, {"b": 1})])
    got = play_tick(trial, NEUTRAL, keeper, received)
    assert got.annotations == (
        (2, "striker", {"a": 1}),
        (3, "striker", {"a": 2}),
        (1, "keeper", {"b": 1}),
        (4, "keeper", {"made_at": 4, "by": "keeper"}),
    )
    assert log == ["keeper.act@4", "keeper.annotation"]  # a decided action is not a player


def test_without_annotations_no_player_is_asked() -> None:
    trial = PenaltyTrial(seed=4)
    log: list[str] = []
    got = play_tick(trial, Logged("striker", log), Logged("keeper", log), keep_annotations=False)
    assert log == ["striker.act@0", "keeper.act@0"]
    assert got.annotations == () and trial.trace.annotations == []


class Numpy:
    """A player computing in numpy, out of range: the tick applies the sanitised action."""

    def act(self, obs: Observation) -> Action:
        return Action(np.float64(2.5), np.float32(-0.5), np.nan, np.bool_(False), 0)  # type: ignore[arg-type]

    def annotation(self) -> dict[str, object] | None:
        return {"belief": np.array([0.25, np.nan])}


def test_actions_and_annotations_come_out_plain() -> None:
    trial = PenaltyTrial(seed=5)
    got = play_tick(trial, Numpy(), NEUTRAL)
    assert got.striker_action == Action(1.0, -0.5, 0.0, False, 0)
    assert [type(v) for v in got.striker_action] == [float, float, float, bool, int]
    assert trial.trace.actions("striker") == [got.striker_action]
    assert got.annotations == ((0, "striker", {"belief": [0.25, None]}),)


def test_the_outcome_is_the_last_event_of_the_last_tick() -> None:
    trial = kick_scene()
    s, k = Logged("striker", [], KICK), Logged("keeper", [])
    last: Tick | None = None
    while not trial.done:
        last = play_tick(trial, s, k, keep_annotations=False)
    assert last is not None and last.events[-1].kind == "outcome"
    assert last.events[-1].detail["outcome"] == trial.outcome.value  # type: ignore[union-attr]
    assert last.tick == trial.tick - 1
    with pytest.raises(TrialOver):
        play_tick(trial, s, k)


def test_play_trial_is_play_tick_until_the_outcome() -> None:
    played = play_trial(Logged("striker", [], KICK), Logged("keeper", [], DIVE_LEFT), seed=1)
    trial = PenaltyTrial(seed=1)
    s, k = Logged("striker", [], KICK), Logged("keeper", [], DIVE_LEFT)
    while not trial.done:
        play_tick(trial, s, k)
    assert played.trace.flat == trial.trace.flat
    assert played.trace.annotations == trial.trace.annotations
    assert played.trace.events == trial.trace.events
