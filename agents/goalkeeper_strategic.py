"""The strategic goalkeeper: the paper's expert human-controlled goalkeeper, modelled.

Section 5.2 names what makes the expert harder than HAG: he sees the field with
his own eyes (full visibility), and he learns to anticipate the striker's moves
over the trials of a set. This keeper models both, plus the expert's patience:

- Full visibility: ``wants_full_visibility`` asks the runner for exact,
  undelayed sensing (``SensingConfig(full_visibility=True)``).
- Anticipation: the shot line is read from the striker's heading pushed ahead
  by its turning rate, blended with the bearing from the striker to the ball (a
  striker walking round the ball shows where it will kick before it faces
  there), and the kick's wind-up is read when the striker stops dead behind the
  ball.
- Reluctance to commit: the keeper goes to the read side only as far as its
  belief that this side is the real one, so with no knowledge it stays central.
- Adaptation: a trial is cut into *episodes*, maximal spells in which the read
  side stays the same. The keeper learns, per episode number (1st, 2nd, 3rd or
  later), how often the striker shot from it (Beta counts), how long the
  abandoned episodes (the feints) lasted, and how wide it shoots. ``reset``
  forgets all of it. docs/strategic_keeper.md gives the model in full.

Frame: the field frame of server/core/geometry.py; the keeper faces theta = pi.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from agents.base import Agent
from server.core.geometry import FieldGeometry, wrap_angle
from server.core.types import Action, Observation, Outcome, Role

REACTION_S = 0.2  # a human operator's perception-to-action delay on reading the striker
GAIN = 6.0  # walk fraction per metre of position error
ANTICIPATION_S = 0.4  # how far ahead the striker's turn is extrapolated
MAX_TURN_LEAD = 0.6  # rad: cap on the extrapolated turn
TURN_SMOOTHING = 0.3  # weight of the newest turn-rate sample (exponential average)
NEAR_BALL = 0.45  # m: within this the striker's bearing to the ball says where it aims
SIDE_ENTER = 0.15  # m of predicted crossing: a side is read beyond this
SIDE_LEAVE = 0.05  # m: and given up inside this (hysteresis)
MAX_EPISODE = 3  # episodes numbered 1, 2 and "3 or later"
PRIOR_WIDTH = 0.43  # m: crossing of a corner shot at the keeper line, before any is seen
COMMIT = 0.9  # fraction of the expected crossing the keeper goes to
STILL_EPS = 1e-9  # m per tick: a striker this still is frozen in its kick wind-up
MIN_BALL_SPEED = 0.3  # m/s towards the goal that counts as a shot


@dataclass(slots=True)
class Episode:
    number: int  # 1, 2 or MAX_EPISODE (for the 3rd and later)
    side: int  # +1 left (+y), -1 right
    start_t: float
    end_t: float


@dataclass(slots=True)
class Habits:
    """What the keeper has learned about this striker in the current set."""

    shot_from: list[int] = field(default_factory=lambda: [0] * MAX_EPISODE)
    left: list[int] = field(default_factory=lambda: [0] * MAX_EPISODE)
    feint_holds: list[list[float]] = field(default_factory=lambda: [[] for _ in range(MAX_EPISODE)])
    widths: list[float] = field(default_factory=list)

    def p_real(self, number: int) -> float:
        """Posterior mean that episode ``number`` is the one shot from (Beta(1, 1) prior)."""
        i = number - 1
        return (self.shot_from[i] + 1.0) / (self.shot_from[i] + self.left[i] + 2.0)

    def p_real_after(self, number: int, held_s: float) -> float:
        """``p_real`` given that the episode has lasted ``held_s`` so far.

        A feint ends after some hold; a real episode lasts until the kick. Having
        lasted ``held_s`` is likelier for the real one by 1 / S(held_s), with S
        the (Laplace-smoothed) share of this striker's feints that lasted longer.
        """
        p = self.p_real(number)
        holds = self.feint_holds[number - 1]
        survive = (sum(h > held_s for h in holds) + 1.0) / (len(holds) + 2.0)
        return p / (p + (1.0 - p) * survive)

    def width(self) -> float:
        """Expected |crossing| of a shot at the keeper line: prior of one pseudo-shot."""
        return (PRIOR_WIDTH + sum(self.widths)) / (1 + len(self.widths))


class StrategicGoalkeeper(Agent):
    name = "strategic"
    roles = (Role.KEEPER,)
    wants_full_visibility = True

    def __init__(self, learning: bool = True, reaction_s: float = REACTION_S) -> None:
        super().__init__()
        self.learning = learning
        self.reaction_s = reaction_s
        self.habits = Habits()
        self._begin_trial()

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        super().reset(geometry, role, seed)
        self.habits = Habits()
        self._begin_trial()

    def start_trial(self, index: int) -> None:
        self._begin_trial()

    def _begin_trial(self) -> None:
        self._prev: Observation | None = None
        self._seen: deque[Observation] = deque()
        self._omega = 0.0
        self._read_side = 0
        self._episodes: list[Episode] = []
        self._shot_episode: Episode | None = None
        self._shot_width: float | None = None
        self._belief = 0.5
        self._target_y = 0.0
        self._windup = False

    # --- reading the striker -------------------------------------------------------

    def _crossing(self, obs: Observation, aim: float) -> float:
        """Where a ball kicked from its current spot along ``aim`` meets the keeper line."""
        line_x = self.geometry.keeper_line_x
        if math.cos(aim) <= 1e-3:
            return obs.ball.y
        return obs.ball.y + math.tan(aim) * (line_x - obs.ball.x)

    def read_aim(self, obs: Observation) -> float:
        """The anticipated kick heading: turn extrapolated, blended with the bearing to the ball."""
        s = obs.opponent
        lead = max(-MAX_TURN_LEAD, min(MAX_TURN_LEAD, self._omega * ANTICIPATION_S))
        heading = wrap_angle(s.theta + lead)
        bx, by = obs.ball.x - s.x, obs.ball.y - s.y
        if math.hypot(bx, by) > NEAR_BALL:
            return heading
        bearing = math.atan2(by, bx)
        return wrap_angle(heading + 0.5 * wrap_angle(bearing - heading))

    def _update_kinematics(self, obs: Observation) -> None:
        prev = self._prev
        self._windup = False
        if prev is not None and obs.t > prev.t:
            dt = obs.t - prev.t
            w = wrap_angle(obs.opponent.theta - prev.opponent.theta) / dt
            self._omega += TURN_SMOOTHING * (w - self._omega)
            moved = abs(obs.opponent.x - prev.opponent.x) + abs(obs.opponent.y - prev.opponent.y)
            turned = abs(obs.opponent.theta - prev.opponent.theta)
            near = math.hypot(obs.ball.x - obs.opponent.x, obs.ball.y - obs.opponent.y)
            self._windup = moved < STILL_EPS and turned < STILL_EPS and near < NEAR_BALL
        self._prev = obs

    def _update_episodes(self, obs: Observation, cross: float) -> None:
        side = self._read_side
        if side == 0 and abs(cross) > SIDE_ENTER:
            side = 1 if cross > 0 else -1
        elif side != 0 and (abs(cross) < SIDE_LEAVE or cross * side < -SIDE_ENTER):
            side = 0 if cross * side >= -SIDE_ENTER else -side
        if side != 0 and side != self._read_side:
            n = min(len(self._episodes) + 1, MAX_EPISODE)
            self._episodes.append(Episode(n, side, obs.t, obs.t))
        if self._episodes and side != 0:
            self._episodes[-1].end_t = obs.t
        self._read_side = side

    # --- acting ------------------------------------------------------------------

    def _perceived(self, obs: Observation) -> Observation:
        """The observation of ``reaction_s`` ago: what the operator is acting on now."""
        self._seen.append(obs)
        while len(self._seen) > 1 and self._seen[1].t <= obs.t - self.reaction_s + 1e-9:
            self._seen.popleft()
        return self._seen[0]

    def act(self, obs: Observation) -> Action:
        seen = self._perceived(obs)
        if obs.kicked:
            # The dive reacts to the ball itself: a trained reflex, on current sight.
            return self._after_kick(obs)
        self._update_kinematics(seen)
        aim = self.read_aim(seen)
        cross = self._crossing(seen, aim)
        self._update_episodes(seen, cross)
        limit = self.geometry.box_half_width - self.geometry.robot_radius
        if self._windup:
            # The kick is coming along the striker's present heading: commit fully.
            self._belief = 1.0
            self._target_y = self._crossing(seen, seen.opponent.theta)
        elif self._read_side != 0 and self._episodes:
            ep = self._episodes[-1]
            p = self.habits.p_real_after(ep.number, obs.t - ep.start_t)
            self._belief = p
            self._target_y = COMMIT * ep.side * self.habits.width() * (2.0 * p - 1.0)
        else:
            self._belief = 0.5
            self._target_y = 0.0
        self._target_y = max(-limit, min(limit, self._target_y))
        return self._walk_to(obs, self._target_y)

    def _after_kick(self, obs: Observation) -> Action:
        if self._shot_episode is None and self._episodes:
            self._shot_episode = self._episodes[-1]
        vx, vy = obs.ball_velocity
        if vx < MIN_BALL_SPEED:
            return self._walk_to(obs, self._target_y)
        cross = obs.ball.y + vy / vx * (obs.own.x - obs.ball.x)
        if self._shot_width is None:
            self._shot_width = abs(
                obs.ball.y + vy / vx * (self.geometry.keeper_line_x - obs.ball.x)
            )
        g = self.geometry
        off = cross - obs.own.y
        if g.robot_radius * 0.5 <= abs(off) <= g.robot_radius + g.dive_reach + 0.1:
            side_field = 1.0 if off > 0 else -1.0
            return Action(dive=1 if side_field * math.cos(obs.own.theta) > 0 else -1)
        self._target_y = cross
        return self._walk_to(obs, cross)

    def _walk_to(self, obs: Observation, y: float) -> Action:
        own = obs.own
        ex = self.geometry.keeper_line_x - own.x
        ey = y - own.y
        c, s = math.cos(own.theta), math.sin(own.theta)
        lx, ly = c * ex + s * ey, -s * ex + c * ey
        turn = wrap_angle(math.pi - own.theta)
        return Action(_clip(GAIN * lx), _clip(GAIN * ly), _clip(2.0 * turn))

    def end_trial(self, outcome: Outcome) -> None:
        if not self.learning:
            return
        shot = self._shot_episode
        if shot is not None:
            for ep in self._episodes:
                if ep is shot:
                    break
                self.habits.left[ep.number - 1] += 1
                self.habits.feint_holds[ep.number - 1].append(ep.end_t - ep.start_t)
            self.habits.shot_from[shot.number - 1] += 1
        if self._shot_width is not None:
            self.habits.widths.append(self._shot_width)

    def annotation(self) -> dict[str, object] | None:
        ep = self._episodes[-1] if self._episodes else None
        return {
            "read_side": self._read_side,
            "episode": None if ep is None else ep.number,
            "belief_real": round(self._belief, 4),
            "target_y": round(self._target_y, 4),
            "windup": self._windup,
        }


def _clip(v: float) -> float:
    return max(-1.0, min(1.0, v))


def _register() -> None:
    from agents.registry import register

    register("strategic", _factory)


def _factory(variant: str | None) -> StrategicGoalkeeper:
    if variant is None:
        return StrategicGoalkeeper()
    if variant == "no-learning":
        return StrategicGoalkeeper(learning=False)
    raise ValueError(f"unknown variant of 'strategic': {variant!r}; known: no-learning")


_register()
