"""Scripted pads for the tests: what a player's hands would do, poll by poll."""

from __future__ import annotations

from teleop.pad import PadState, state

WALK_POLLS = 50  # 1 s at 50 Hz of the stick fully up
TAP_EVERY = 10  # then creep forward and tap A every 0.2 s until the kick is taken


def striker_approach_and_kick(n: int) -> PadState:
    """Walk up to the ball (it lies 0.5 m ahead, straight towards the goal) and kick.

    Open loop: a second at full speed covers about 0.17 m of the 0.25 m to reach,
    then the robot creeps at about 0.06 m/s (stick at 0.45: (0.45 - 0.24) / 0.76
    = 0.28 of top speed) and taps A every 0.2 s, 1.3 cm apart, well inside the
    foot's 0.10 m reach. Taps before the ball is in reach are rejected by the
    referee; the first one in reach kicks, later ones are ignored.
    """
    if n < WALK_POLLS:
        return state({"lefty": -1.0})
    buttons = ("a",) if n % TAP_EVERY == 0 else ()
    return state({"lefty": -0.45}, buttons)
