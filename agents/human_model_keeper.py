"""Human-model keepers: a person in the keeper's seat with a pad, as agents/human_model.py
is for strikers.

A person keeping goal in the study (issue 22's keeper condition, the paper's EHCG seat
without its expertise) watches the striker turn and walks across the goal to where it
seems to aim, then dives when they see the ball come. What makes it a person and not
HAG (agents/goalkeeper_heuristic.py, whose reading of the heading it shares):

  - perception lags: every decision uses what was seen ``reaction_s`` ago (0.15-0.3 s,
    a person's choice reaction time at a pad), and the stick is re-decided only every
    ``decide_s``, so inputs are piecewise constant;
  - the aim is read roughly: the shot line is followed only ``follow`` of the way from
    the centre, with an error drawn per trial, and a thumb on the stick gives a few
    push levels with tremor (the striker model's pad, ``agents.human_model._press``);
  - the dive comes ``dive_delay_s`` after the kick is seen, to the side the ball seems
    to go, the wrong way with probability ``wrong_dive_p``; a keeper who guesses
    (``guess_p``) dives as soon as the striker stands still behind the ball.

``human-keeper:N`` is subject N, its parameters drawn from N (``KeeperSubject.of``);
skill in [0, 1] is spread over ``SUBJECTS`` as for the strikers. ``human-keeper``
alone picks a subject per set from the set's seed. Frame: the field frame of
arena_core/geometry.py; the keeper faces theta = pi.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from agents.base import Agent
from agents.human_model import SUBJECTS, _press
from agents.registry import register
from arena_core.geometry import FieldGeometry, wrap_angle
from arena_core.types import Action, Observation, Role

GAIN = 5.0  # desired walk fraction per metre of error, before the thumb
MIN_BALL_SPEED = 0.3  # m/s towards the goal line that a person reads as a shot
STILL_S = 0.5  # a guesser dives once the striker has stood this long behind the ball


@dataclass(frozen=True, slots=True)
class KeeperSubject:
    index: int
    skill: float
    reaction_s: float  # perception lag of every decision
    decide_s: float  # how often the stick is re-decided
    stick_noise: float
    push: float  # the full push, a fraction of the stick's travel
    follow: float  # fraction of the read shot line's crossing the keeper goes to
    aim_error_m: float  # sd of the per-trial error of the read crossing
    dive_delay_s: float  # after seeing the ball move
    wrong_dive_p: float
    guess_p: float  # probability per trial of diving early on a still striker

    @staticmethod
    def of(n: int) -> KeeperSubject:
        r = np.random.default_rng(np.random.SeedSequence([n, 0x4B454550]))
        order = np.random.default_rng(0x4B534B4C).permutation(SUBJECTS)
        k = int(order[n % SUBJECTS])
        skill = float(np.clip((k + r.uniform(0.0, 1.0)) / SUBJECTS, 0.0, 1.0))
        u = 1.0 - skill
        return KeeperSubject(
            index=n,
            skill=skill,
            reaction_s=0.15 + 0.15 * u * float(r.uniform(0.6, 1.0)),
            decide_s=0.08 + 0.1 * u,
            stick_noise=float(r.uniform(0.01, 0.05)),
            push=float(np.clip(0.75 + 0.25 * skill + r.uniform(-0.05, 0.05), 0.5, 1.0)),
            follow=0.75 + 0.25 * skill,
            aim_error_m=0.03 + 0.12 * u,
            dive_delay_s=0.05 + 0.15 * u,
            wrong_dive_p=0.05 + 0.25 * u,
            guess_p=0.3 * u * float(r.uniform(0.3, 1.0)),
        )


class HumanModelKeeper(Agent):
    name = "human-keeper"
    roles = (Role.KEEPER,)

    def __init__(self, subject: int | None = None) -> None:
        super().__init__()
        self.fixed_subject = subject
        self.subject = KeeperSubject.of(subject if subject is not None else 0)
        self.start_trial(0)

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        super().reset(geometry, role, seed)
        n = self.fixed_subject
        if n is None:
            n = int(self.rng.integers(0, SUBJECTS))
        self.subject = KeeperSubject.of(n)
        self._announced = False

    def start_trial(self, index: int) -> None:
        s = self.subject
        self.seen: deque[Observation] = deque()
        self.aim_error = float(self.rng.normal(0.0, s.aim_error_m))
        self.guesses = bool(self.rng.random() < s.guess_p)
        self.held = (0.0, 0.0, 0.0)
        self.next_decision_t = 0.0
        self.dive_at: float | None = None
        self.dive_side = 0
        self.dived = False
        self.still_since: float | None = None
        self._last_seen: Observation | None = None
        self._announced = False

    def _percept(self, obs: Observation) -> Observation:
        """What the person has taken in: the observation ``reaction_s`` old."""
        self.seen.append(obs)
        lag = self.subject.reaction_s
        while len(self.seen) > 1 and self.seen[1].t <= obs.t - lag:
            self.seen.popleft()
        return self.seen[0]

    def act(self, obs: Observation) -> Action:
        seen = self._percept(obs)
        if self.dived:
            return Action()
        if self.dive_at is None:
            self._watch_for_shot(seen, obs.t)
        if self.dive_at is not None and obs.t >= self.dive_at:
            self.dived = True
            return Action(dive=self.dive_side)
        if obs.t >= self.next_decision_t:
            self.next_decision_t = obs.t + self.subject.decide_s * float(self.rng.uniform(0.7, 1.3))
            self._decide(seen, obs)
        return self._noisy(*self.held)

    def _watch_for_shot(self, seen: Observation, now: float) -> None:
        s, g = self.subject, self.geometry
        vx, vy = seen.ball_velocity
        if seen.kicked and abs(vx) >= MIN_BALL_SPEED:
            own = seen.own
            cross = seen.ball.y + vy / vx * (own.x - seen.ball.x)
            if abs(cross - own.y) <= g.robot_radius * 0.5:
                return  # straight at the keeper: stand
            side = self._side_towards(cross - own.y, own.theta)
            if self.rng.random() < s.wrong_dive_p:
                side = -side
            self.dive_side, self.dive_at = side, now + s.dive_delay_s
            return
        prev, self._last_seen = self._last_seen, seen
        if self.guesses and not seen.kicked and prev is not None:
            # A still striker behind the ball is about to shoot: a guesser commits.
            striker, before = seen.opponent, prev.opponent
            near = math.dist((striker.x, striker.y), (seen.ball.x, seen.ball.y)) < 0.3
            moving = math.dist((before.x, before.y), (striker.x, striker.y)) > 1e-3
            if not near or moving:
                self.still_since = None
            elif self.still_since is None:
                self.still_since = seen.t
            elif seen.t - self.still_since >= STILL_S:
                off = self._crossing(seen) - seen.own.y
                self.dive_side = self._side_towards(off or 1.0, seen.own.theta)
                self.dive_at = now

    @staticmethod
    def _side_towards(off_field_y: float, theta: float) -> int:
        """Dive sign (+1 its left) towards a field-frame y offset, as HAG turns it."""
        side_field = 1.0 if off_field_y > 0 else -1.0
        return 1 if side_field * math.cos(theta) > 0 else -1

    def _crossing(self, seen: Observation) -> float:
        """Where the person thinks the shot crosses the keeper's line (field y)."""
        g = self.geometry
        theta = seen.opponent.theta
        bx, by = seen.ball
        y = by if math.cos(theta) <= 1e-3 else by + math.tan(theta) * (g.keeper_line_x - bx)
        lim = g.box_half_width - g.robot_radius
        return max(-lim, min(lim, self.subject.follow * y + self.aim_error))

    def _decide(self, seen: Observation, now: Observation) -> None:
        g, s = self.geometry, self.subject
        ox, oy, oth = now.own  # a person sees their own robot well enough
        ey = self._crossing(seen) - oy
        ex = g.keeper_line_x - ox
        c, sn = math.cos(oth), math.sin(oth)
        lx, ly = c * ex + sn * ey, -sn * ex + c * ey
        turn = max(-1.0, min(1.0, 2.0 * wrap_angle(math.pi - oth)))
        want = [max(-1.0, min(1.0, GAIN * v)) for v in (lx, ly)]
        h = self.held
        self.held = (
            _press(want[0], h[0], s.push),
            _press(want[1], h[1], s.push),
            _press(turn, h[2], s.push),
        )

    def _noisy(self, dx: float, dy: float, dtheta: float) -> Action:
        n = self.rng.normal(0.0, self.subject.stick_noise, 3)
        c = [max(-1.0, min(1.0, v + float(e))) for v, e in zip((dx, dy, dtheta), n, strict=True)]
        return Action(c[0], c[1], c[2])

    def annotation(self) -> dict[str, object] | None:
        if self._announced:
            return None
        self._announced = True
        s = self.subject
        return {
            "subject": s.index,
            "skill": round(s.skill, 3),
            "reaction_s": round(s.reaction_s, 3),
        }


def _factory(variant: str | None) -> Agent:
    if variant is None:
        return HumanModelKeeper(None)
    try:
        n = int(variant)
    except ValueError:
        raise ValueError(
            f"human-keeper variant must be a subject number, got {variant!r}"
        ) from None
    if n < 0:
        raise ValueError(f"human-keeper subject must be >= 0, got {n}")
    return HumanModelKeeper(n)


register("human-keeper", _factory)
