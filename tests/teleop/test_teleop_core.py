"""The pad drives the real core: the mapping's directions are the field's directions."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest

from agents.goalkeeper_heuristic import HeuristicGoalkeeper
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.trial import PenaltyTrial
from arena_core.types import NEUTRAL, Role, TrialConfig
from teleop.mapping import PadMapper
from teleop.pad import PadState, ScriptedPad, state

from .scripts import striker_approach_and_kick


def drive(
    role: Role, script: Callable[[int], PadState], ticks: int | None = None, seed: int = 0
) -> tuple[PenaltyTrial, list[tuple[str, int, dict[str, object]]]]:
    """Play one trial with ``script`` on ``role``'s pad and HAG (or nothing) on the other."""
    trial = PenaltyTrial(TrialConfig(), seed, 0, DEFAULT_GEOMETRY)
    hag = HeuristicGoalkeeper()
    hag.reset(DEFAULT_GEOMETRY, Role.KEEPER, seed)
    hag.start_trial(0)
    pad, mapper = ScriptedPad(script), PadMapper(role)
    events = []
    while not trial.done and (ticks is None or trial.tick < ticks):
        ours = mapper.map(pad.poll()).action
        if role is Role.STRIKER:
            evs = trial.step(ours, hag.act(trial.observation(Role.KEEPER)))
        else:
            evs = trial.step(NEUTRAL, ours)
        events += [(e.kind, e.tick, e.detail) for e in evs]
    return trial, events


def test_scripted_striker_walks_up_and_kicks_once() -> None:
    start = PenaltyTrial(TrialConfig(), 0, 0, DEFAULT_GEOMETRY).state().striker
    trial, events = drive(Role.STRIKER, striker_approach_and_kick)
    kinds = [k for k, _, _ in events]
    assert kinds.count("kick") == 1
    assert "ball_struck" in kinds and trial.outcome is not None
    # The taps before the kick were out of reach and rejected; none after it counts.
    kick_tick = next(t for k, t, _ in events if k == "kick")
    assert all(t < kick_tick for k, t, _ in events if k == "kick_rejected")
    assert trial.state().striker.x > start.x + 0.2


@pytest.mark.parametrize(
    ("role", "axes", "field_change"),
    [
        # The striker faces +x (the goal): its left is the field's +y.
        (Role.STRIKER, {"lefty": -1.0}, ("x", +1)),
        (Role.STRIKER, {"lefty": 1.0}, ("x", -1)),
        (Role.STRIKER, {"leftx": -1.0}, ("y", +1)),
        (Role.STRIKER, {"leftx": 1.0}, ("y", -1)),
        (Role.STRIKER, {"rightx": -1.0}, ("theta", +1)),
        (Role.STRIKER, {"rightx": 1.0}, ("theta", -1)),
        # The keeper faces -x (the striker): its left is the field's -y.
        (Role.KEEPER, {"lefty": -1.0}, ("x", -1)),
        (Role.KEEPER, {"leftx": -1.0}, ("y", -1)),
        (Role.KEEPER, {"leftx": 1.0}, ("y", +1)),
        (Role.KEEPER, {"rightx": -1.0}, ("theta", +1)),  # from pi, wrapping to -pi
    ],
)
def test_stick_directions_on_the_field(
    role: Role, axes: dict[str, float], field_change: tuple[str, int]
) -> None:
    before = PenaltyTrial(TrialConfig(), 0, 0, DEFAULT_GEOMETRY).state()
    trial, _ = drive(role, lambda n: state(axes), ticks=25)
    after = trial.state()
    pose_before = before.striker if role is Role.STRIKER else before.keeper
    pose_after = after.striker if role is Role.STRIKER else after.keeper
    field, sign = field_change
    moved = getattr(pose_after, field) - getattr(pose_before, field)
    if field == "theta":
        moved = (moved + math.pi) % (2 * math.pi) - math.pi
    assert moved * sign > 0.02
    for other in {"x", "y", "theta"} - {field}:  # one stick direction moves one coordinate
        assert abs(getattr(pose_after, other) - getattr(pose_before, other)) < 0.01


@pytest.mark.parametrize(("leftx", "side", "dy_sign"), [(-1.0, 1, -1), (1.0, -1, 1)])
def test_keeper_dives_to_the_sticks_side(leftx: float, side: int, dy_sign: int) -> None:
    trial, events = drive(
        Role.KEEPER, lambda n: state({"leftx": leftx}, ("a",) if n == 5 else ()), ticks=60
    )
    dives = [d for k, _, d in events if k == "dive"]
    assert dives == [{"side": side}]  # +1: the keeper's own left
    assert trial.state().keeper_dive == side
    assert (trial.state().keeper.y - DEFAULT_GEOMETRY.keeper_start[1]) * dy_sign > 0
