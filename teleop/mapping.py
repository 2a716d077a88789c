"""Pad state -> the robot's action (section 4.1 of the paper).

The default table (``teleop.config.DEFAULT_CONFIG``, documented in docs/teleop.md):

  left stick up / down      dx  forward / backward   (robot frame)
  left stick left / right   dy  step left / right
  right stick left / right  dtheta  turn counter-clockwise / clockwise
  A                         kick (striker only)
  A + left stick to a side  dive to that side (keeper only; the keeper's own
                            left or right, as ``Action.dive``)
  Y / X                     mark the last finished trial successful / not
  B                         give the trial in play up (before the kick): "conceded"

Every axis passes a scaled dead zone first: values within it are the device's
noise and read as 0, and the rest of the range is stretched back to (0, 1] so
the slowest walk stays reachable. The dead zone is per axis, like the paper's
activity threshold is per input, which also lets a player walk straight ahead
without a sideways drift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from arena_core.types import NEUTRAL, Action, Role
from teleop.config import DEFAULT_CONFIG, AxisBinding, TeleopConfig
from teleop.pad import PadState


def apply_dead_zone(value: float, dead_zone: float) -> float:
    """0 for |value| <= dead_zone (and for NaN); else rescaled to (0, 1] keeping the sign."""
    a = abs(value)
    if not math.isfinite(value) or a <= dead_zone:
        return 0.0
    return math.copysign((min(a, 1.0) - dead_zone) / (1.0 - dead_zone), value)


@dataclass(frozen=True, slots=True)
class Command:
    """What one poll asks for: the action to send and, on a button press, a mark.

    ``mark`` is True when the player pressed the "successful" button at this
    poll, False for "not successful", None otherwise. ``connected`` is False
    when the pad is gone (the action is then neutral).
    """

    action: Action
    mark: bool | None = None
    connected: bool = True
    quit: bool = False
    concede: bool = False  # the concede button was pressed at this poll


class PadMapper:
    """Maps the polls of one pad to commands for one role.

    Stateless for the action (a held kick button is sent as held; the core
    kicks on the press edge only, so holding it kicks once). Marks fire on the
    press of their button, once per press.
    """

    def __init__(self, role: Role, config: TeleopConfig = DEFAULT_CONFIG) -> None:
        self.role = role
        self.config = config
        self._previous: frozenset[str] = frozenset()

    def _axis(self, state: PadState, binding: AxisBinding) -> float:
        return binding.sign * apply_dead_zone(state.axis(binding.axis), self.config.dead_zone)

    def map(self, state: PadState) -> Command:
        if not state.connected:
            self._previous = frozenset()
            return Command(NEUTRAL, connected=False, quit=state.quit)
        cfg = self.config
        dx, dy = self._axis(state, cfg.dx), self._axis(state, cfg.dy)
        dtheta = self._axis(state, cfg.dtheta)
        kick = self.role is Role.STRIKER and cfg.kick in state.buttons
        dive = 0
        if self.role is Role.KEEPER and cfg.dive in state.buttons and dy != 0.0:
            dive = 1 if dy > 0.0 else -1  # dy > 0 is the robot's own left, as Action.dive
        pressed = state.buttons - self._previous
        self._previous = state.buttons
        mark: bool | None = None
        if cfg.mark_successful in pressed:
            mark = True
        elif cfg.mark_unsuccessful in pressed:
            mark = False
        concede = cfg.concede in pressed
        action = Action(dx, dy, dtheta, kick, dive)
        return Command(action, mark=mark, quit=state.quit, concede=concede)
