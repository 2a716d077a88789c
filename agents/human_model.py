"""Human-model strikers: scripted players that press a gamepad the way a person does.

The paper's demonstrations and its human-controlled strikers (30 subjects, 5
trials each against HAG) were people with an Xbox pad. This project has no
recordings of people, so these players stand in for them. Each subject N has
its own parameters, drawn deterministically from N (``Subject.of(N)``):

  - everyone knows the trick: line up on one corner, hold while the keeper
    follows, switch to the other corner and shoot;
  - a style (N mod 5): ``one-turn``, ``double-feint`` (one corner, the other,
    back again, in most trials), ``hesitant`` (often pauses, lined up on the
    shot, before pressing kick), ``slow`` (a gentle push) and ``fast`` (full
    push, short hold); any subject double-feints now and then;
  - skill in [0, 1], spread evenly over the 30 subjects: reaction time, how
    deep in the corner and how precisely it aims, how tightly it lines up,
    how firmly it pushes, how often it reads the keeper and hesitates;
  - reaction time: the stick is re-decided only every reaction interval, so
    inputs are piecewise constant, as a thumb on a stick is;
  - push levels: a full push (above the activity threshold psi = 0.4) and a
    fine push (below it), plus stick noise, so the inputs cross psi where the
    subject starts and stops a move: what segmentation into tactics needs.

``human-model:N`` is subject N. ``human-model`` alone picks a subject among the
first ``SUBJECTS`` at random per set (from the set's seed), so that a set
samples the population. Movement goals come from ``agents.striker_skills``;
the pad model turns them into presses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agents.base import Agent
from agents.registry import register
from agents.striker_skills import aim_at, ball_at_foot, line_up, ready_to_kick
from arena_core.geometry import FieldGeometry
from arena_core.types import Action, Observation, Pose, Role, Vec2

SUBJECTS = 30
STYLES = ("one-turn", "double-feint", "hesitant", "slow", "fast")
DEADZONE = 0.12  # desired fractions below this: thumb off the stick
HOLD_SLACK = 2.0  # a feint counts as lined up at this multiple of the kick tolerances
KICK_PRESS_S = 0.1  # how long the button stays down
KICK_WAIT_S = 0.6  # a subject waits this long for the kick to happen before going on


@dataclass(frozen=True, slots=True)
class Subject:
    index: int
    style: str
    skill: float
    reaction_s: float
    stick_noise: float
    push: float  # the full push level, a fraction of the stick's travel
    hold_s: tuple[float, float]  # range of the feint's hold, once lined up
    corner_inset: float  # m inside the post where the subject aims
    aim_noise: float  # rad, standard deviation of the chosen aim
    tol_pos: float  # m: how close to the kick spot before pressing kick
    tol_angle: float  # rad
    reads_keeper: float  # probability of shooting away from the keeper's side
    anticipation: float  # fraction of the robot's motion over a reaction interval foreseen
    closer: float  # m: how much nearer the ball than striker_skills' kick spot it stands
    double_p: float = 0.0  # probability that a trial is a double feint
    hesitate_p: float = 0.0  # probability of pausing after the switch, before the shot
    hesitate_s: float = 0.0  # how long such a pause lasts

    @staticmethod
    def of(n: int) -> Subject:
        """Subject n. Everyone knows the trick (feint one corner, switch, shoot); skill
        sets how quickly and cleanly they do it.

        Skill is spread evenly over the population (a shuffled stratified draw),
        so that 30 subjects range from novices to the best. Skill drives reaction
        time, how far into the corner and how precisely they aim, how tightly
        they line up, how firmly they push and how often they hesitate; the style
        (n mod 5) adds a habit: double feints, hesitation after the switch, a
        gentle push, or a short hold at full push.
        """
        r = np.random.default_rng(np.random.SeedSequence([n, 0x48554D]))
        style = STYLES[n % len(STYLES)]
        # Stratified: subject n's skill lies in its own thirtieth of [0, 1].
        order = np.random.default_rng(0x534B494C).permutation(SUBJECTS)
        k = int(order[n % SUBJECTS])
        skill = float(np.clip((k + r.uniform(0.0, 1.0)) / SUBJECTS, 0.0, 1.0))
        u = 1.0 - skill
        push = float(np.clip(0.8 + 0.2 * skill + r.uniform(-0.05, 0.05), 0.45, 1.0))
        hold_lo = float(r.uniform(0.4, 1.5))
        hold = (hold_lo, hold_lo + float(r.uniform(0.3, 1.2)))
        double_p = float(r.uniform(0.0, 0.15))
        hesitate_p = 0.3 * u * float(r.uniform(0.5, 1.0))
        hesitate_s = float(r.uniform(0.3, 0.6)) + 0.8 * u
        if style == "slow":
            push = float(r.uniform(0.7, 0.85))
        elif style == "fast":
            push = 1.0
            hold = (float(r.uniform(0.2, 0.6)), float(r.uniform(0.8, 1.5)))
        elif style == "double-feint":
            double_p = float(r.uniform(0.5, 0.9))
        elif style == "hesitant":
            hesitate_p = float(r.uniform(0.4, 0.8))
        return Subject(
            index=n,
            style=style,
            skill=skill,
            reaction_s=0.05 + 0.12 * u + float(r.uniform(0.0, 0.03)),
            stick_noise=float(r.uniform(0.01, 0.05)),
            push=push,
            hold_s=hold,
            corner_inset=0.05 + 0.16 * u * float(r.uniform(0.5, 1.0)),
            aim_noise=0.01 + 0.06 * u,
            tol_pos=0.03 + 0.03 * u,
            tol_angle=0.05 + 0.07 * u,
            reads_keeper=0.6 + 0.4 * skill,
            anticipation=0.35 * skill,
            closer=float(r.uniform(0.0, 0.02)),
            double_p=double_p,
            hesitate_p=hesitate_p,
            hesitate_s=hesitate_s,
        )


def _ball_nearer(obs: Observation, aim: float, by: float) -> Observation:
    """The observation with the ball moved ``by`` towards the striker along ``aim``.

    ``striker_skills`` lines up with the body 5 cm off the ball, 0.20 m from its
    centre; a person stands up to 2 cm closer (nearer still, the line-up
    nudges the ball and the shot suffers), so the skills are given a ball that
    much nearer.
    """
    b = obs.ball
    return obs._replace(ball=Vec2(b.x - by * math.cos(aim), b.y - by * math.sin(aim)))


LEVELS = (0.0, 0.25, 0.7, 1.0)  # thumb positions: off, gentle (below psi), firm, full
UP_AT = (DEADZONE, 0.55, 0.9)  # desired fraction that moves the thumb up from level k
DOWN_AT = (0.0, DEADZONE * 0.5, 0.3, 0.75)  # ... and down from level k


def _press(v: float, held: float, push: float) -> float:
    """A desired walk fraction as a thumb gives it, given what the thumb holds now.

    The thumb rests on a few positions and, like a person's, moves only for a
    clear change (hysteresis between positions), so inputs are long plateaus
    that cross psi = 0.4 where a move starts or ends, as in figure 4 of the paper.
    """
    a = min(abs(v), 1.0)
    k = min(range(len(LEVELS)), key=lambda i: abs(LEVELS[i] * push - abs(held)))
    if held != 0.0 and v * held < 0:
        k = 0  # the other way: the thumb comes back first
    while k < len(LEVELS) - 1 and a >= UP_AT[k]:
        k += 1
    while k > 0 and a < DOWN_AT[k]:
        k -= 1
    return math.copysign(LEVELS[k] * push, v) if k else 0.0


class HumanModelStriker(Agent):
    name = "human-model"
    roles = (Role.STRIKER,)

    def __init__(self, subject: int | None = None) -> None:
        super().__init__()
        self.fixed_subject = subject
        self.subject = Subject.of(subject if subject is not None else 0)

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        super().reset(geometry, role, seed)
        n = self.fixed_subject
        if n is None:
            n = int(self.rng.integers(0, SUBJECTS))
        self.subject = Subject.of(n)
        self._announced = False

    def start_trial(self, index: int) -> None:
        s, rng = self.subject, self.rng
        first = 1 if rng.random() < 0.5 else -1
        if rng.random() < s.double_p:
            self.plan = [first, -first, first]
        else:
            self.plan = [first, -first]
        # A pause after the last switch (the robot stands facing the shot's corner).
        self.pause_s = s.hesitate_s if rng.random() < s.hesitate_p else 0.0
        self.switched_t: float | None = None
        self.holds = [float(rng.uniform(*s.hold_s)) for _ in self.plan]
        self.aim_jitter = [float(rng.normal(0.0, s.aim_noise)) for _ in self.plan]
        self.phase = 0
        self.lined_up_t: float | None = None
        self.side = self.plan[0]
        self.held = (0.0, 0.0, 0.0)
        self.next_decision_t = 0.0
        self.kick_until: float | None = None
        self._last_own: tuple[float, Pose] | None = None
        self._announced = False

    def _aim(self, obs: Observation) -> float:
        g, s = self.geometry, self.subject
        target = (g.goal_line_x + 0.2, self.side * (g.half_goal - s.corner_inset))
        return aim_at(obs, target) + self.aim_jitter[self.phase]

    def _decide_side(self, obs: Observation) -> int:
        planned = self.plan[self.phase]
        if self.rng.random() >= self.subject.reads_keeper:
            return planned
        # Reading the keeper: shoot to the side it is not on (its y, as seen).
        return -1 if obs.opponent.y > 0 else 1

    def act(self, obs: Observation) -> Action:
        s = self.subject
        if obs.kicked:
            return self._noisy(0.0, 0.0, 0.0)
        if self.kick_until is not None:
            if obs.t < self.kick_until:
                return self._noisy(0.0, 0.0, 0.0, kick=True)
            if obs.t < self.kick_until + KICK_WAIT_S:
                return self._noisy(0.0, 0.0, 0.0)
            self.kick_until = None  # the kick did not happen (ball out of reach): go on
        if obs.t >= self.next_decision_t:
            step = s.reaction_s * float(self.rng.uniform(0.7, 1.3))
            self.next_decision_t = obs.t + step
            self._decide(self._anticipated(obs, step), obs)
            self._last_own = (obs.t, obs.own)
        return self._noisy(*self.held)

    def _anticipated(self, obs: Observation, ahead_s: float) -> Observation:
        """The observation as the subject expects it when its next decision is due.

        People release the stick before the robot arrives, judging its speed;
        without this a thumb that only moves every reaction interval overshoots.
        """
        if self._last_own is None:
            return obs
        t0, p0 = self._last_own
        dt = obs.t - t0
        if dt <= 0.0:
            return obs
        h = ahead_s * self.subject.anticipation / dt
        own = obs.own
        dth = math.remainder(own.theta - p0.theta, math.tau)
        pred = Pose(own.x + (own.x - p0.x) * h, own.y + (own.y - p0.y) * h, own.theta + dth * h)
        return obs._replace(own=pred)

    def _decide(self, obs: Observation, seen: Observation) -> None:
        """``obs`` as anticipated at the next decision, ``seen`` as it is now."""
        g, s = self.geometry, self.subject
        aim = self._aim(obs)
        obs = _ball_nearer(obs, aim, s.closer)
        last = self.phase == len(self.plan) - 1
        if last and ready_to_kick(obs, aim, g, s.tol_pos, s.tol_angle) and ball_at_foot(seen, g):
            # A hesitant subject, lined up on the shot, waits a moment before pressing.
            if self.switched_t is None:
                self.switched_t = obs.t
            if obs.t - self.switched_t < self.pause_s:
                self.held = (0.0, 0.0, 0.0)
                return
            self.kick_until = obs.t + KICK_PRESS_S
            self.held = (0.0, 0.0, 0.0)
            return
        slack = HOLD_SLACK
        if not last and ready_to_kick(obs, aim, g, s.tol_pos * slack, s.tol_angle * slack):
            if self.lined_up_t is None:
                self.lined_up_t = obs.t
            if obs.t - self.lined_up_t >= self.holds[self.phase]:
                self.phase += 1
                self.lined_up_t = None
                self.side = (
                    self._decide_side(obs)
                    if self.phase == len(self.plan) - 1
                    else self.plan[self.phase]
                )
                aim = self._aim(obs)
        want = line_up(obs, aim, g)
        h = self.held
        self.held = (
            _press(want.dx, h[0], s.push),
            _press(want.dy, h[1], s.push),
            _press(want.dtheta, h[2], s.push),
        )

    def _noisy(self, dx: float, dy: float, dtheta: float, kick: bool = False) -> Action:
        n = self.rng.normal(0.0, self.subject.stick_noise, 3)
        c = [max(-1.0, min(1.0, v + float(e))) for v, e in zip((dx, dy, dtheta), n, strict=True)]
        return Action(c[0], c[1], c[2], kick=kick)

    def annotation(self) -> dict[str, object] | None:
        if self._announced:
            return None
        self._announced = True
        s = self.subject
        return {"subject": s.index, "style": s.style, "skill": round(s.skill, 3)}


def _factory(variant: str | None) -> Agent:
    if variant is None:
        return HumanModelStriker(None)
    try:
        n = int(variant)
    except ValueError:
        raise ValueError(f"human-model variant must be a subject number, got {variant!r}") from None
    if n < 0:
        raise ValueError(f"human-model subject must be >= 0, got {n}")
    return HumanModelStriker(n)


register("human-model", _factory)
