"""Keepers of our own: four answering a feint differently from HAG (issue 13), and
four that a person would try against BIS (issue 21).

They exist to test whether BIS's online learning (equations 13 and 14) helps
against keepers that neither the templates (recorded against HAG) nor any
tuning ever saw. Each is HAG (``goalkeeper_heuristic.py``: walk to where the
striker's heading line meets the keeper's line, dive at a shot) changed in one
way, so that the keeper's response to a tactic differs from the one the
templates hold in a known direction:

- ``keeper-slow``: walks at 45 % of HAG's speed. It follows a feint as HAG
  does but covers less ground while the feint is held, and recovers slowly:
  responses smaller than the templates', in both directions.
- ``keeper-late``: acts on the striker's heading as it was 0.5 s ago (on top
  of the network delay). It follows a feint fully, late, and is late again
  after the switch: responses of the templates' size, shifted in time.
- ``keeper-hedge``: goes only 70 % of the way to HAG's point, staying near the
  centre. A feint moves it less far; so does the real shot: the keeper
  offsets of the target regions are rarely reached.
- ``keeper-eager``: goes 1.5 times as far from the centre as HAG's point
  (within the box). A feint moves it further than the templates expect, and it
  has further to come back.

The keepers a person would try (issue 21): each is what someone at the play
page might do to see whether the robot striker can be beaten without skill.

- ``keeper-still``: never moves and never dives (a person who leaves the pad
  alone). The striker must shoot past a keeper on the centre line.
- ``keeper-still-dive``: stands still on the centre line and dives once the
  ball is kicked, with HAG's dive rule (towards the ball's predicted crossing,
  when it passes within the dive's reach plus 0.1 m).
- ``keeper-centre``: HAG's rule, but its target point kept within
  ``CENTRE_LIMIT_M`` = 0.12 m of the goal's centre; dives on the kick like HAG.
  It follows the striker's heading a little, never far enough for a feint to
  draw it aside.
- ``keeper-wander``: walks to random points within ``WANDER_LIMIT_M`` = 0.15 m
  of the centre, a new point every 0.5 to 2 s (drawn from the keeper's seeded
  generator), ignoring the striker; dives on the kick like HAG.
"""

from __future__ import annotations

from collections import deque

from agents.goalkeeper_heuristic import DIVE_LEFT, DIVE_RIGHT, HeuristicGoalkeeper
from agents.registry import register
from arena_core.geometry import FieldGeometry
from arena_core.types import NEUTRAL, Action, Observation, Role

SLOW_SPEED = 0.45  # fraction of HAG's walk command
LATE_S = 0.5  # extra delay on the striker's heading, s
HEDGE_FRACTION = 0.7  # of HAG's lateral target
EAGER_FRACTION = 1.5
CENTRE_LIMIT_M = 0.12  # keeper-centre: its target within this of the centre line
WANDER_LIMIT_M = 0.15  # keeper-wander: its random points within this of the centre line
WANDER_HOLD_S = (0.5, 2.0)  # keeper-wander: how long it walks to one point, s


class SlowKeeper(HeuristicGoalkeeper):
    name = "keeper-slow"

    def act(self, obs: Observation) -> Action:
        a = super().act(obs)
        if a.dive:
            return a
        return Action(SLOW_SPEED * a.dx, SLOW_SPEED * a.dy, a.dtheta)


class ScaledKeeper(HeuristicGoalkeeper):
    """HAG walking to ``fraction`` of its lateral target (clipped to the box)."""

    fraction = 1.0

    def target_y(self, obs: Observation) -> float:
        y = self.fraction * super().target_y(obs)
        return max(-self.limit, min(self.limit, y))


class HedgeKeeper(ScaledKeeper):
    name = "keeper-hedge"
    fraction = HEDGE_FRACTION


class EagerKeeper(ScaledKeeper):
    name = "keeper-eager"
    fraction = EAGER_FRACTION


class LateKeeper(HeuristicGoalkeeper):
    name = "keeper-late"

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        super().reset(geometry, role, seed)
        self._seen: deque[tuple[float, float]] = deque()

    def start_trial(self, index: int) -> None:
        self._seen = deque()

    def target_y(self, obs: Observation) -> float:
        seen = self._seen
        seen.append((obs.t, obs.opponent.theta))
        while len(seen) > 1 and obs.t - seen[1][0] >= LATE_S:
            seen.popleft()
        theta = seen[0][1]
        return super().target_y(obs._replace(opponent=obs.opponent._replace(theta=theta)))


class StillKeeper(HeuristicGoalkeeper):
    """Never moves, never dives: the neutral input every tick."""

    name = "keeper-still"

    def act(self, obs: Observation) -> Action:
        return NEUTRAL


class StillDiveKeeper(HeuristicGoalkeeper):
    """Stands where it is; once the ball is kicked, HAG's dive rule."""

    name = "keeper-still-dive"

    def act(self, obs: Observation) -> Action:
        dive = self._dive(obs)
        if dive:
            return DIVE_LEFT if dive > 0 else DIVE_RIGHT
        return NEUTRAL


class CentreKeeper(HeuristicGoalkeeper):
    """HAG with its target point kept within ``CENTRE_LIMIT_M`` of the centre line."""

    name = "keeper-centre"

    def target_y(self, obs: Observation) -> float:
        y = super().target_y(obs)
        return max(-CENTRE_LIMIT_M, min(CENTRE_LIMIT_M, y))


class WanderKeeper(HeuristicGoalkeeper):
    """Walks to random points near the centre, ignoring the striker; HAG's dive."""

    name = "keeper-wander"

    def start_trial(self, index: int) -> None:
        self._point = 0.0
        self._until = -1.0

    def target_y(self, obs: Observation) -> float:
        if obs.t >= self._until:
            self._point = float(self.rng.uniform(-WANDER_LIMIT_M, WANDER_LIMIT_M))
            self._until = obs.t + float(self.rng.uniform(*WANDER_HOLD_S))
        return self._point


KEEPERS: dict[str, type[HeuristicGoalkeeper]] = {
    k.name: k for k in (SlowKeeper, LateKeeper, HedgeKeeper, EagerKeeper)
}
# The keepers a person would try against BIS (issue 21).
PERSON_KEEPERS: dict[str, type[HeuristicGoalkeeper]] = {
    k.name: k for k in (StillKeeper, StillDiveKeeper, CentreKeeper, WanderKeeper)
}
KEEPERS.update(PERSON_KEEPERS)

for _name, _cls in KEEPERS.items():
    register(_name, lambda variant, cls=_cls: cls())
