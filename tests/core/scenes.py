"""Scene set-up for core tests: place bodies with ``set_scene``, then drive the real loop."""

from __future__ import annotations

import math
from dataclasses import replace

from arena_core.trial import PenaltyTrial
from arena_core.types import NEUTRAL, Action, Event, SensingConfig, TrialConfig, Vec2

EXACT = SensingConfig(full_visibility=True)


def exact_config(**kw: object) -> TrialConfig:
    """A config with exact sensing and no kick noise, for hand-checked scenes."""
    base = TrialConfig(striker_sensing=EXACT, keeper_sensing=EXACT)
    kick = replace(base.kick, speed_noise=0.0, direction_noise=0.0)
    return replace(base, kick=kick, **kw)  # type: ignore[arg-type]


def shoot(trial: PenaltyTrial, speed: float, heading: float) -> None:
    """Put the ball in motion as a kick would, so the referee judges the shot."""
    v = Vec2(speed * math.cos(heading), speed * math.sin(heading))
    trial.set_scene(ball_velocity=v)
    trial.referee.kick_command_t = trial.t
    trial.referee.contact_t = trial.t


def run(
    trial: PenaltyTrial,
    striker: Action = NEUTRAL,
    keeper: Action = NEUTRAL,
    max_ticks: int = 10_000,
) -> list[Event]:
    events: list[Event] = []
    for _ in range(max_ticks):
        if trial.done:
            break
        events += trial.step(striker, keeper)
    return events


def kinds(events: list[Event]) -> list[str]:
    return [e.kind for e in events]
