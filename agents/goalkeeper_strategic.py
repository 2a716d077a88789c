"""The strategic goalkeeper: the paper's expert human-controlled goalkeeper, modelled.

Section 5.2 names what makes the expert harder than HAG: he sees the field with
his own eyes (full visibility), and he learns to anticipate the striker's moves
over the trials of a set. Yet he is a person at a gamepad, and the paper's
striker still scored 36.8% against him. This keeper models both sides:

Strengths
- Full visibility: ``seat_needs`` asks every runner for exact, undelayed
  sensing (``SensingConfig(full_visibility=True)``; see ``arena_core.tick``).
- Anticipation: the shot line is read from the striker's heading pushed ahead
  by its turning rate, blended with the bearing from the striker to the ball,
  and the kick's wind-up is read when the striker stands still behind the ball.
- Reluctance to commit: the keeper goes to the read side only as far as its
  belief that this side is the real one, so with no knowledge it stays central.
- Adaptation: a trial is cut into *episodes*, maximal spells in which the read
  side stays the same. The keeper learns, per episode number (1st, 2nd, 3rd or
  later), how often the striker shot from it (Beta counts), how long the
  abandoned episodes (the feints) lasted, and how wide it shoots. ``reset``
  forgets all of it.

Human limits (``Operator``, every figure drawn from the keeper's own rng)
- Reaction time: each decision (a new read side or episode, the wind-up seen, a
  correction) acts on what was seen a reaction time ago, drawn per decision.
- A gamepad: stick tremor (noise), a dead zone, and over/undershoot: each move
  goes a random fraction too far or too short, and is corrected only after the
  robot has settled and the operator has reacted again.
- The wind-up is recognised only once the striker has stood still a while.
- The dive reacts to the ball after a (short, trained) reaction time.
- Conservatism: learned beliefs move the keeper only part of the way (``trust``).

docs/strategic_keeper.md gives the model and every parameter in full.

Frame: the field frame of arena_core/geometry.py; the keeper faces theta = pi.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from agents.base import Agent
from agents.goalkeeper_operator import MAX_EPISODE, Episode, Habits, Operator
from arena_core.geometry import FieldGeometry, wrap_angle
from arena_core.tick import SeatNeeds
from arena_core.types import Action, Observation, Outcome, Role

GAIN = 6.0  # walk fraction per metre of position error
ANTICIPATION_S = 0.4  # how far ahead the striker's turn is extrapolated
MAX_TURN_LEAD = 0.6  # rad: cap on the extrapolated turn
TURN_SMOOTHING = 0.3  # weight of the newest turn-rate sample (exponential average)
NEAR_BALL = 0.45  # m: within this the striker's bearing to the ball says where it aims
SIDE_ENTER = 0.15  # m of predicted crossing: a side is read beyond this
SIDE_LEAVE = 0.05  # m: and given up inside this (hysteresis)
COMMIT = 0.9  # fraction of the expected crossing the keeper goes to
STILL_EPS = 1e-9  # m per tick: a striker this still is frozen in its kick wind-up
MIN_BALL_SPEED = 0.3  # m/s towards the goal that counts as a shot
SETTLED = 0.03  # m from its aimed point at which the operator sees a move as done
CORRECT_TOL = 0.05  # m of error left after a move that prompts a correction


class StrategicGoalkeeper(Agent):
    name = "strategic"
    roles = (Role.KEEPER,)
    seat_needs = SeatNeeds(full_visibility=True)

    def __init__(self, learning: bool = True, operator: Operator | None = None) -> None:
        super().__init__()
        self.learning = learning
        self.operator = operator or Operator()
        self.operator.validate()
        self.habits = self._fresh_habits()
        self._begin_trial()

    def _fresh_habits(self) -> Habits:
        return Habits(prior_real=self.operator.prior_real, prior_feint=self.operator.prior_feint)

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        super().reset(geometry, role, seed)
        self.habits = self._fresh_habits()
        self._begin_trial()

    def start_trial(self, index: int) -> None:
        self._begin_trial()

    def _begin_trial(self) -> None:
        self._prev: Observation | None = None
        self._seen: deque[Observation] = deque()
        self._perceived_t = -math.inf
        self._omega = 0.0
        self._read_side = 0
        self._episodes: list[Episode] = []
        self._shot_episode: Episode | None = None
        self._shot_width: float | None = None
        self._belief = 0.5
        self._target_y = 0.0
        self._windup = False
        self._still_since: float | None = None
        # The operator's current decision: its reaction time, its over/undershoot
        # factor, where the robot stood when it was taken, and the point aimed at.
        self._decision: tuple[int, int, bool] = (0, 0, False)
        self._reaction_s = self.operator.reaction_min_s
        self._stroke = 1.0
        self._anchor_y = 0.0
        self._aim_y = 0.0
        self._hold_until = -math.inf
        self._tremor = np.zeros(2)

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
        if prev is not None and obs.t > prev.t:
            dt = obs.t - prev.t
            w = wrap_angle(obs.opponent.theta - prev.opponent.theta) / dt
            self._omega += TURN_SMOOTHING * (w - self._omega)
            moved = abs(obs.opponent.x - prev.opponent.x) + abs(obs.opponent.y - prev.opponent.y)
            turned = abs(obs.opponent.theta - prev.opponent.theta)
            near = math.hypot(obs.ball.x - obs.opponent.x, obs.ball.y - obs.opponent.y)
            if moved < STILL_EPS and turned < STILL_EPS and near < NEAR_BALL:
                if self._still_since is None:
                    self._still_since = prev.t
            else:
                self._still_since = None
        if obs is not prev:
            self._prev = obs
        since = self._still_since
        self._windup = since is not None and obs.t - since >= self.operator.notice_still_s - 1e-9

    def _update_episodes(self, obs: Observation, cross: float) -> None:
        side = self._read_side
        if side == 0 and abs(cross) > SIDE_ENTER:
            side = 1 if cross > 0 else -1
        elif side != 0 and (abs(cross) < SIDE_LEAVE or cross * side < -SIDE_ENTER):
            side = 0 if cross * side >= -SIDE_ENTER else -side
        if side != 0 and side != self._read_side:
            n = min(len(self._episodes) + 1, MAX_EPISODE)
            guess = float(self.rng.random()) if self.operator.guessing else 0.5
            self._episodes.append(Episode(n, side, obs.t, obs.t, guess))
        if self._episodes and side != 0:
            self._episodes[-1].end_t = obs.t
        self._read_side = side

    # --- the operator ------------------------------------------------------------

    def _perceive(self, now: float) -> Observation:
        """The newest observation at least one reaction time old, never older than the last.

        A longer reaction time drawn for a new decision does not make the operator
        see the past again: he keeps what he saw until the lag has caught up.
        """
        cutoff = now - self._reaction_s + 1e-9
        keep = self.operator.reaction_max_s + self.operator.dive_reaction_s + 0.1
        while len(self._seen) > 1 and self._seen[1].t <= cutoff:
            self._seen.popleft()
        while len(self._seen) > 1 and self._seen[0].t < now - keep:
            self._seen.popleft()
        seen = self._seen[0]
        if seen.t < self._perceived_t and self._prev is not None:
            return self._prev
        self._perceived_t = seen.t
        return seen

    def _decide(self, own_y: float, now: float, pause: bool) -> None:
        """A new decision: draw its reaction time and how far off the move will be."""
        op = self.operator
        self._reaction_s = float(self.rng.uniform(op.reaction_min_s, op.reaction_max_s))
        self._stroke = 1.0 + op.correction_sd * float(self.rng.standard_normal())
        self._stroke = max(0.3, min(1.7, self._stroke))
        self._anchor_y = own_y
        if pause:
            # A correction starts only once the operator has noticed the error.
            self._hold_until = now + self._reaction_s

    def _stick(self, a: Action, dt: float) -> Action:
        """What the pad sends for the intended walk: tremor added, then the dead zone."""
        op = self.operator
        if op.stick_noise > 0.0 and dt > 0.0:
            decay = math.exp(-dt / op.stick_noise_tau_s)
            shock = op.stick_noise * math.sqrt(1.0 - decay * decay)
            self._tremor = decay * self._tremor + shock * self.rng.standard_normal(2)
        dx = _dead(_clip(a.dx + float(self._tremor[0])), op.dead_zone)
        dy = _dead(_clip(a.dy + float(self._tremor[1])), op.dead_zone)
        return Action(dx, dy, _dead(a.dtheta, op.dead_zone), a.kick, a.dive)

    # --- acting ------------------------------------------------------------------

    def act(self, obs: Observation) -> Action:
        dt = obs.t - self._seen[-1].t if self._seen else 0.0
        self._seen.append(obs)
        if obs.kicked:
            return self._after_kick(obs, dt)
        seen = self._perceive(obs.t)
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
            p = self.habits.p_real_after(ep.number, seen.t - ep.start_t)
            b = 0.5 + self.operator.trust * (p - 0.5)
            self._belief = b
            if self.operator.guessing:
                # Probability matching: the side is followed if the belief beats this
                # episode's draw, else the operator goes the other way, as far as he is sure.
                side = ep.side if b >= min(ep.guess, 0.5) else -ep.side
                reach = side * abs(2.0 * b - 1.0)
            else:
                reach = ep.side * (2.0 * b - 1.0)
            self._target_y = COMMIT * self.habits.width() * reach
        else:
            self._belief = 0.5
            self._target_y = 0.0
        self._target_y = max(-limit, min(limit, self._target_y))
        decision = (self._read_side, len(self._episodes), self._windup)
        own_y = obs.own.y
        if decision != self._decision:
            self._decision = decision
            self._decide(own_y, obs.t, pause=False)
        elif (
            obs.t >= self._hold_until
            and abs(self._aim_y - own_y) < SETTLED
            and abs(self._target_y - own_y) > CORRECT_TOL
        ):
            self._decide(own_y, obs.t, pause=True)
        if obs.t >= self._hold_until:
            self._aim_y = self._anchor_y + self._stroke * (self._target_y - self._anchor_y)
            self._aim_y = max(-limit, min(limit, self._aim_y))
        return self._stick(self._walk_to(obs, self._aim_y), dt)

    def _after_kick(self, obs: Observation, dt: float) -> Action:
        if self._shot_episode is None and self._episodes:
            self._shot_episode = self._episodes[-1]
        if self._shot_width is None and obs.ball_velocity.x >= MIN_BALL_SPEED:
            vx, vy = obs.ball_velocity
            line_x = self.geometry.keeper_line_x
            self._shot_width = abs(obs.ball.y + vy / vx * (line_x - obs.ball.x))
        # The operator sees the shot a dive reaction time late (the line is the same).
        seen = next(
            (
                o
                for o in reversed(self._seen)
                if o.t <= obs.t - self.operator.dive_reaction_s + 1e-9
            ),
            self._seen[0],
        )
        vx, vy = seen.ball_velocity
        if not seen.kicked or vx < MIN_BALL_SPEED:
            return self._stick(self._walk_to(obs, self._aim_y), dt)
        cross = seen.ball.y + vy / vx * (obs.own.x - seen.ball.x)
        g = self.geometry
        off = cross - obs.own.y
        if g.robot_radius * 0.5 <= abs(off) <= g.robot_radius + g.dive_reach + 0.1:
            side_field = 1.0 if off > 0 else -1.0
            return Action(dive=1 if side_field * math.cos(obs.own.theta) > 0 else -1)
        self._aim_y = cross
        return self._stick(self._walk_to(obs, cross), dt)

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
            "aim_y": round(self._aim_y, 4),
            "reaction_s": round(self._reaction_s, 3),
            "windup": self._windup,
        }


def _clip(v: float) -> float:
    return max(-1.0, min(1.0, v))


def _dead(v: float, zone: float) -> float:
    return 0.0 if abs(v) < zone else v


def _register() -> None:
    from agents.registry import register

    register("strategic", _factory, needs=StrategicGoalkeeper.seat_needs)


def _factory(variant: str | None) -> StrategicGoalkeeper:
    if variant is None:
        return StrategicGoalkeeper()
    if variant == "no-learning":
        return StrategicGoalkeeper(learning=False)
    raise ValueError(f"unknown variant of 'strategic': {variant!r}; known: no-learning")


_register()
