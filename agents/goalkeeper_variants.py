"""Four keepers of our own, each answering a feint differently from HAG (issue 13).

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
"""

from __future__ import annotations

from collections import deque

from agents.goalkeeper_heuristic import HeuristicGoalkeeper
from agents.registry import register
from arena_core.geometry import FieldGeometry
from arena_core.types import Action, Observation, Role

SLOW_SPEED = 0.45  # fraction of HAG's walk command
LATE_S = 0.5  # extra delay on the striker's heading, s
HEDGE_FRACTION = 0.7  # of HAG's lateral target
EAGER_FRACTION = 1.5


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


KEEPERS: dict[str, type[HeuristicGoalkeeper]] = {
    k.name: k for k in (SlowKeeper, LateKeeper, HedgeKeeper, EagerKeeper)
}

for _name, _cls in KEEPERS.items():
    register(_name, lambda variant, cls=_cls: cls())
