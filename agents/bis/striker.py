"""The Bayesian interaction shaping striker, ``bis`` (the paper's ISS).

Per control tick it estimates the joint state from its ``Observation`` (its
own pose, the keeper's delayed pose brought forward by the keeper's velocity)
and:
  - when the target test holds (``ShapingModel.locate``): the current region
    (equation 4) is a target region and the keeper is at least as far out as
    that region's keepers were, or the shot it is lined up for beats the
    keeper as believed (``agents/bis/shot.py``, issue 21), makes the short
    last move (line up for the region's mean heading, or the likeliest shot
    near its heading) and kicks once the heading matches and the ball is at
    its foot;
  - from ``time_limit_s - last_shot_s`` on, otherwise, lines up for its
    likeliest shot and takes it (no timeout while a shot has a chance);
  - otherwise runs the current tactic; when the tactic ends it records the
    keeper's responses (equation 13, measured on the same keeper estimate as
    equation 4) and the region reached (equation 14), and
    every u tactics samples (Algorithm 1) and selects (equation 12) a new
    sequence, whose first tactic it runs next (from the nearest region with
    tactics when it stands in a target region it may not kick from yet);
  - when no sampled sequence reaches a target, and the tactic graph offers a
    tactic nearer one, runs that tactic (section 3.3.2's fallback).

Running a tactic (the paper: its action followed for dt, after which the
striker expects to be at the tactic's target state): the demonstrated mean
input is fed forward and a proportional term steers towards the tactic's
target striker pose, so the demonstrator's pace is kept and the noisy walk is
corrected. A moving tactic ends after dt or once its target pose is reached; a
tactic whose mean input stays below psi on every axis runs its whole dt.
``execution="mean"`` holds the mean action instead, as the paper words it.

Variants (``bis:no-update``, ``bis:random``, ``bis:mean``, ...) and the ``bis``
factory: ``agents/bis/variants.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.base import Agent
from agents.bis.notes import region_note, same_note
from agents.bis.regions import to_region_coords
from agents.bis.shaping import Choice, ShapingModel, ShapingParams, Step
from agents.bis.templates import Templates, load_default
from agents.bis.variants import LEARNING_ONLY as LEARNING_ONLY  # (re-exported)
from agents.bis.variants import ExecutionParams
from agents.striker_skills import FOOT_MARGIN, ball_at_foot, line_up
from arena_core.geometry import FieldGeometry, wrap_angle
from arena_core.types import NEUTRAL, Action, Observation, Outcome, Role, Vec2

POS_GAIN = 6.0
TURN_GAIN = 3.0
KICK_RETRY_S = 0.8  # a kick not seen within this long was rejected: carry on
VELOCITY_WINDOW_S = 0.2  # the keeper's velocity is measured over this much of its track
STEP_IN = 0.03  # m: the line-up spot is this much further from the ball than the kick spot
STEP_IN_RETRY = 0.02  # m further in after each kick that was not seen
STEP_IN_MAX = 0.07  # m: the spot and the foot window at most 4 cm nearer than at first
DIVE_MARGIN = 0.10  # m beyond the dive's reach where a keeper's dive (or none) is learned

_TEMPLATES: Templates | None = None
# Per trial: sample+select decisions, sampled sequences whose last expected region
# is a target (of N_S per decision), decisions taken by the fallback, completed
# tactics, and those whose reached region was the expected one (eq. 14's rho_c = rho').
DIAGNOSTICS = ("decisions", "reaching", "fallbacks", "tactics", "reached")


def default_templates() -> Templates:
    """The shipped templates, read once per process (they are immutable)."""
    global _TEMPLATES
    if _TEMPLATES is None:
        _TEMPLATES = load_default()
    return _TEMPLATES


@dataclass(slots=True)
class Running:
    """The tactic being executed and what was seen of the keeper since it began."""

    step: Step
    started: float
    keeper: list[np.ndarray]
    times: list[float]
    waiting: bool


class BisStriker(Agent):
    name = "bis"
    roles = (Role.STRIKER,)

    def __init__(
        self,
        params: ShapingParams | None = None,
        execution: ExecutionParams | None = None,
        templates: Templates | None = None,
    ) -> None:
        super().__init__()
        self.params = params or ShapingParams()
        self.execution = execution or ExecutionParams()
        self._templates = templates
        self.model: ShapingModel | None = None
        self._note: dict[str, Any] | None = None
        self._published: dict[str, Any] | None = None

    # --- lifecycle ---------------------------------------------------------------------

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        super().reset(geometry, role, seed)
        templates = self._templates or default_templates()
        self.model = ShapingModel(templates, self.params)  # beliefs afresh per set
        self._published = None
        # Per trial of the set: the counters of DIAGNOSTICS (learning harness).
        self.diagnostics: list[dict[str, int]] = []

    def start_trial(self, index: int) -> None:
        self.running: Running | None = None
        self.plan: list[Step] = []
        self.choice: Choice | None = None
        self.since_selection = 0
        self.kick_t: float | None = None
        self.region = -1
        self._keeper_seen: list[tuple[float, float, float]] = []
        self._keeper_est = np.zeros(3)  # the keeper pose eq. 13 measures, set per tick
        self._keeper_vy = 0.0  # the keeper's lateral velocity, m/s (field frame)
        self._last_aim: float | None = None  # the last shot's heading, once chosen
        self._shot_in_reach = False  # the last kick's shot passed within the keeper's reach
        self._saw_dive = False
        self._saw_kicked = False  # the ball left the foot this trial
        # The last kick: (ball's arrival time, side, full walk, keeper y then, keeper y seen last).
        self._shot: tuple[float, float, float, float, float] | None = None
        self._step_in = STEP_IN  # grows after each kick the referee did not see
        self._diag = dict.fromkeys(DIAGNOSTICS, 0)

    def end_trial(self, outcome: Outcome) -> None:
        self.running = None
        if self.model is not None and self._shot_in_reach:
            self.model.update_dive(self._saw_dive, outcome == Outcome.SAVED)
        if self.model is not None and self._shot is not None and self._saw_kicked:
            _, side, walk, y0, y1 = self._shot
            self.model.update_reaction(side * (y1 - y0) / walk)
        if self.model is not None:
            self.model.forget_trial()
        self.diagnostics.append(dict(self._diag))

    # --- acting ------------------------------------------------------------------------

    def act(self, obs: Observation) -> Action:
        m = self.model
        assert m is not None, "reset() before act()"
        if obs.kicked:
            self._saw_dive = self._saw_dive or obs.opponent_dived
            self._saw_kicked = True
            shot = self._shot
            if shot is not None and obs.t <= shot[0]:
                self._shot = (shot[0], shot[1], shot[2], shot[3], obs.opponent.y)
            return NEUTRAL
        if self.kick_t is not None:
            if obs.t - self.kick_t < KICK_RETRY_S:
                return NEUTRAL
            self.kick_t = None
            # Not seen: the ball was out of the foot's real reach (its own pose is off).
            self._step_in = min(self._step_in + STEP_IN_RETRY, STEP_IN_MAX)
        keeper_now = self._keeper_now(obs)
        # Equation 13's responses are moves of R' in the state space of the
        # regions, so they are measured on the same keeper estimate as eq. 4.
        self._keeper_est = (
            np.array(keeper_now, dtype=float)
            if self.execution.respond_on == "estimate"
            else np.array(obs.opponent, dtype=float)
        )
        z = to_region_coords(np.array([*obs.own, *keeper_now]))
        # One target test for eq. 4, Algorithm 1, eq. 14 and the kick (ShapingModel.locate).
        self.region, keeper_ok = m.locate(z, self._keeper_vy)
        in_target = bool(m.is_target[self.region])
        aim: float | None = None
        if keeper_ok:
            # A demonstrated target region (shoot along its mean heading) or an
            # open shot along the heading the striker is lined up on.
            if m.open_shot(z, self._keeper_vy):
                aim = m.best_shot(z, self._keeper_vy, around=float(z[2]))
            else:
                aim = float(m.templates.regions[self.region].mean[2])
        elif obs.t >= self.execution.time_limit_s - self.execution.last_shot_s:
            if self._last_aim is None:
                self._last_aim = m.best_shot(z, self._keeper_vy)
            aim = self._last_aim
        if aim is not None:
            if self.running is not None:
                self._observe_keeper(obs)
                self._complete(obs)
            self._annotate(obs)
            if self._heading_ok(obs.own.theta, aim) and self._at_foot(obs):
                self.kick_t = obs.t
                self._shot_in_reach = m.shot.in_reach(z, DIVE_MARGIN)
                self._shot = m.shot.kick_record(obs.t, z, obs.opponent.y)
                return Action(kick=True)
            return self._line_up(obs, aim)
        if self.running is not None:
            self._observe_keeper(obs)
            if self._finished(obs):
                self._complete(obs)
        if self.running is None:
            start = m.nearest_shaping_region(z) if in_target else None
            self._next_tactic(obs, z, start)
        self._annotate(obs)
        if self.running is None:
            return NEUTRAL
        return self._drive(obs)

    def _keeper_now(self, obs: Observation) -> tuple[float, float, float]:
        """The keeper's pose now: its exchanged pose is ``opponent_delay_s`` old.

        The templates hold true joint states (the demonstrations' poses), so
        the delayed pose is brought forward by the keeper's velocity over the
        last ``VELOCITY_WINDOW_S`` of observations (equation 4 then compares
        like with like). ``predict_keeper=False`` uses the pose as received.
        """
        k = obs.opponent
        if not self.execution.predict_keeper:
            return (k.x, k.y, k.theta)
        seen = self._keeper_seen
        seen.append((obs.t, k.x, k.y))
        while len(seen) > 2 and obs.t - seen[1][0] >= VELOCITY_WINDOW_S:
            seen.pop(0)
        t0, x0, y0 = seen[0]
        span = obs.t - t0
        if span <= 0.0:
            self._keeper_vy = 0.0
            return (k.x, k.y, k.theta)
        self._keeper_vy = (k.y - y0) / span
        lead = obs.opponent_delay_s / span
        return (k.x + (k.x - x0) * lead, k.y + (k.y - y0) * lead, k.theta)

    def _at_foot(self, obs: Observation) -> bool:
        """``ball_at_foot``, its window brought nearer after kicks that were not seen.

        A kick the referee did not see had the ball out of the foot's real reach:
        the striker's own pose was off (localisation error, 5 cm sd, correlated over
        1.5 s). Each such kick brings the line-up spot and the judged window
        ``STEP_IN_RETRY`` nearer (up to ``STEP_IN_MAX`` - ``STEP_IN``), so the next
        attempt is made nearer the ball as the striker sees it.
        """
        shift = self._step_in - STEP_IN
        if shift <= 0.0:
            return ball_at_foot(obs, self.geometry)
        dx, dy = obs.ball.x - obs.own.x, obs.ball.y - obs.own.y
        c, s = math.cos(obs.own.theta), math.sin(obs.own.theta)
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        near = self.geometry.robot_radius + self.geometry.ball_radius - shift
        return near - 0.01 <= lx <= near + 0.10 - FOOT_MARGIN and abs(ly) <= 0.07 - FOOT_MARGIN

    def _keeper_in_target(self, z: np.ndarray, region: int) -> bool:
        """The keeper part of a target region (``ShapingModel.keeper_part``)."""
        assert self.model is not None
        return self.model.keeper_part(z, region)

    def _heading_ok(self, theta: float, aim: float) -> bool:
        """The striker part of a target region: its heading, about the region's mean.

        Within ``heading_tol`` of the region's mean heading (``aim``) on the
        corner's side, and ``heading_tol / 2`` on the centre's side, where a
        shot is easier to save.
        """
        off = math.copysign(1.0, aim) * wrap_angle(theta - aim)
        tol = self.execution.heading_tol
        return -0.5 * tol <= off <= tol

    def _next_tactic(self, obs: Observation, z: np.ndarray, start: int | None = None) -> None:
        m = self.model
        assert m is not None
        if not self.plan or self.since_selection >= self.params.u:
            seqs = m.sample(z, self.rng, start)
            d = self._diag
            d["decisions"] += 1
            d["reaching"] += sum(1 for q in seqs if q and m.is_target[q[-1].nxt])
            if self.execution.selection == "random":
                cands = [q for q in seqs if q]
                self.choice = (
                    None
                    if not cands
                    else Choice(cands[int(self.rng.integers(len(cands)))], 0.0, False, False)
                )
            else:
                self.choice = m.select(seqs)
                if self.execution.selection == "sample" and self.choice is not None:
                    self.choice = self._sampled(seqs, self.choice)
                if self.execution.descend and (self.choice is None or self.choice.fallback):
                    rho = m.locate(z)[0] if start is None else start
                    step = m.descend(rho)
                    last = None if self.choice is None else self.choice.sequence[-1].nxt
                    if step is not None and (last is None or m.hops[step.nxt] < m.hops[last]):
                        self.choice = Choice((step,), 0.0, bool(m.is_target[step.nxt]), True)
            self.plan = list(self.choice.sequence) if self.choice else []
            self.since_selection = 0
            d["fallbacks"] += bool(self.choice is not None and self.choice.fallback)
        if not self.plan:
            return
        step = self.plan.pop(0)
        a = m.templates.tactics[step.tactic].action
        waiting = bool(np.all(np.abs(a) <= self.execution.psi))
        self.running = Running(step, obs.t, [self._keeper_est.copy()], [obs.t], waiting)

    def _sampled(self, seqs: list[tuple[Step, ...]], choice: Choice) -> Choice:
        """Eq. 12 as a mixed strategy: a sequence drawn with its posterior probability.

        Only when some sequence reaches a target (the fallback stays as it is);
        one uniform draw of the striker's generator per decision.
        """
        if choice.fallback or not choice.posteriors:
            return choice
        cands = [q for q in seqs if q]
        cdf = np.cumsum(choice.posteriors)
        draw = self.rng.random() * cdf[-1]
        i = min(int(np.searchsorted(cdf, draw, side="right")), len(cands) - 1)
        assert self.model is not None
        return Choice(
            cands[i],
            choice.posteriors[i],
            bool(self.model.is_target[cands[i][-1].nxt]),
            False,
            choice.posteriors,
        )

    def _observe_keeper(self, obs: Observation) -> None:
        r = self.running
        assert r is not None
        if obs.t - r.times[-1] >= self.params.n_bar - 1e-9:
            r.keeper.append(self._keeper_est.copy())
            r.times.append(obs.t)

    def _finished(self, obs: Observation) -> bool:
        r = self.running
        assert r is not None and self.model is not None
        elapsed = obs.t - r.started
        dt = float(self.model.dt[r.step.tactic])
        if elapsed >= dt:
            return True
        if r.waiting or self.execution.execution != "target" or not self.execution.end_early:
            return False
        target = self.model.templates.tactics[r.step.tactic].target_state
        own = obs.own
        return (
            math.hypot(target[0] - own.x, target[1] - own.y) < self.execution.reached_pos
            and abs(wrap_angle(float(target[2]) - own.theta)) < self.execution.reached_angle
        )

    def _complete(self, obs: Observation) -> None:
        """Belief updates for the finished tactic (equations 13 and 14)."""
        m, r = self.model, self.running
        assert m is not None and r is not None
        if r.times[-1] < obs.t - 1e-9:
            r.keeper.append(self._keeper_est.copy())
            r.times.append(obs.t)
        m.update_responses(r.step.tactic, r.keeper, r.times)
        m.update_reachability(r.step.prev, r.step.tactic, r.step.nxt, self.region)
        m.update_duration(r.step.tactic, obs.t - r.started)
        self._diag["tactics"] += 1
        self._diag["reached"] += int(r.step.nxt == self.region)
        self.since_selection += 1
        self.running = None

    def _drive(self, obs: Observation) -> Action:
        r, m = self.running, self.model
        assert r is not None and m is not None
        tactic = m.templates.tactics[r.step.tactic]
        if self.execution.execution == "mean":
            a = tactic.action
            return Action(float(a[0]), float(a[1]), float(a[2]))
        if r.waiting and self.execution.hold_still:
            return NEUTRAL
        own = obs.own
        tx, ty, tth = (float(v) for v in tactic.target_state[:3])
        ex, ey = tx - own.x, ty - own.y
        c, s = math.cos(own.theta), math.sin(own.theta)
        # Feed-forward of the demonstrated input on a moving tactic keeps the
        # demonstrator's pace through a chain of tactics (a P-controller alone
        # brakes at every intermediate target); the feedback term steers.
        ff = np.zeros(3) if r.waiting else self.execution.feed_forward * tactic.action
        return Action(
            _clip(ff[0] + POS_GAIN * (c * ex + s * ey)),
            _clip(ff[1] + POS_GAIN * (-s * ex + c * ey)),
            _clip(ff[2] + TURN_GAIN * wrap_angle(tth - own.theta)),
        )

    def _line_up(self, obs: Observation, aim: float) -> Action:
        """The short last move: to the ball's kick spot for heading ``aim`` (the region's)."""
        b = obs.ball
        # STEP_IN as before; after kicks that were not seen, nearer by what they added.
        off = 2.0 * STEP_IN - self._step_in
        nearer = obs._replace(ball=Vec2(b.x - off * math.cos(aim), b.y - off * math.sin(aim)))
        return line_up(nearer, aim, self.geometry)

    # --- annotations -------------------------------------------------------------------

    def _annotate(self, obs: Observation) -> None:
        assert self.model is not None
        self._note = region_note(
            self.model, self.region, self.choice, self.running, self._published is None
        )

    def annotation(self) -> dict[str, object] | None:
        note, self._note = self._note, None
        if note is None or (self._published is not None and same_note(note, self._published)):
            return None
        self._published = note
        return note


def _clip(v: float) -> float:
    return max(-1.0, min(1.0, v))
