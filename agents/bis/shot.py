"""Does the shot BIS is lined up for beat the keeper as BIS believes it? (issue 21)

The paper gives the criterion itself (figure 8): d* above 270 mm, the reach of
the keeper's dive, is "the expected minimum distance required to score". This
module turns it into a probability for a joint state ``z`` (region
coordinates, ``regions.to_region_coords``):

- **The shot.** The striker part must be lined up: the striker within
  ``spot_tol`` of the kick spot behind the ball (on the penalty mark) for its
  own heading theta. The ball then leaves along theta; the striker's belief of
  its heading is off by its localisation error (0.08 rad) and the kick adds
  0.05 rad, so the heading is taken as N(theta, ``heading_sd``^2). Where it
  crosses the keeper's line, y_s = tan(theta) (x' - x_mark), has the sd
  ``heading_sd`` (x' - x_mark) / cos^2(theta) (first order).
- **The goal.** The ball must pass inside the posts: |y| below the inner post
  edge less the ball's radius at the goal line, projected back to the keeper's
  line along the shot (``U``). The keeper is taken on its line of motion
  (``keeper_line_x``), so the shot's part of the test depends on the
  striker's pose alone (``ShotModel.terms``, precomputed per tactic).
- **The keeper.** Its lateral offset y' (the estimate brought forward to now)
  with sd ``keeper_sd``, its lateral velocity v (m/s, field frame), and how far
  it can go before the ball arrives: the kick's wind-up (0.6 s) plus the
  ball's flight to the keeper's line (1.6 m/s, 0.35 m/s^2 of rolling
  friction), less the dive's fall (0.4 s, the dive must be down when the ball
  passes) and the time it takes the keeper to see the striker's heading (the
  exchange delay, 0.2 s). In that time it keeps its velocity and accelerates
  towards either side at ``mobility`` times a walk's 0.5 m/s^2 up to
  ``mobility`` times its 0.25 m/s sideways (a keeper faster than that keeps
  its speed). Then it dives: it covers its body, the dive's 0.27 m and the
  ball's radius (``R`` = 0.4225 m) on the side of the shot.
- **The probability of a goal**: the ball crosses the keeper's line outside
  the keeper's reach on either side and inside the posts,
  P(L+ < y_s < U) + P(-U < y_s < L-), where L+ and L- are the reach's edges
  (their sd ``keeper_sd`` added to the shot's for the edge term).

``mobility`` is what BIS believes of the keeper (``ShapingModel.mobility``:
1 for the templates' keeper, HAG; learned from equation 13's responses).
Vectorised over rows of states; the agent calls it with one row.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.special import ndtr

from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.types import DiveConfig, KickConfig, RobotLimits, SensingConfig

STAND_OFF = 0.05  # m between body and ball when lined up (striker_skills.STAND_OFF)
AIM_STEP = 0.02  # rad between the headings ``best_aim`` compares
AIM_WIDTH = 0.10  # rad either side of the lined-up heading an open shot may correct


@dataclass(frozen=True, slots=True)
class ShotParams:
    """The shot test's constants (docs/bis.md, "The target test")."""

    open_shot: bool = True  # False: only equation 15's demonstrated target regions
    p_goal: float = 0.5  # a shot is a target when its probability of a goal is at least this
    heading_sd: float = math.hypot(
        SensingConfig().own_heading_noise, KickConfig().direction_noise
    )  # rad
    keeper_sd: float = 0.05  # m, the keeper estimate's sd (its own localisation error)
    spot_tol: float = 0.06  # m from the kick spot that counts as lined up
    dive: bool = True  # the keeper is believed to dive (the paper's 270 mm)

    def __post_init__(self) -> None:
        if not 0.0 <= self.p_goal <= 1.0:
            raise ValueError("p_goal must be in [0, 1]")
        if self.heading_sd <= 0 or self.keeper_sd < 0 or self.spot_tol <= 0:
            raise ValueError("heading_sd and spot_tol must be > 0, keeper_sd >= 0")


class ShotTerms(NamedTuple):
    """The part of the test that depends on the striker's pose only (per shot)."""

    lined: np.ndarray  # lined up at the kick spot for its heading
    y_s: np.ndarray  # the shot's crossing of the keeper's line, m
    sd_s: np.ndarray  # its sd, m
    sd_e: np.ndarray  # the sd of the crossing relative to the keeper's reach, m
    t: np.ndarray  # the time the keeper can walk before it must dive, s
    top: np.ndarray  # P(crossing below the left post's limit)
    bottom: np.ndarray  # P(crossing below the right post's limit)
    inside: np.ndarray  # P(between the posts)


class ShotModel:
    """The physics of a penalty shot as the striker knows it (module docstring)."""

    def __init__(
        self, params: ShotParams | None = None, geometry: FieldGeometry = DEFAULT_GEOMETRY
    ) -> None:
        self.params = params or ShotParams()
        g = geometry
        kick, dive, walk = KickConfig(), DiveConfig(), RobotLimits()
        self.mark_x, self.mark_y = g.penalty_mark
        self.goal_x = g.goal_line_x
        self.line_x = g.keeper_line_x  # where the keeper meets the shot
        self.spot_d = g.robot_radius + g.ball_radius + STAND_OFF
        # The inner post edge less the ball: the widest crossing that scores, at the line.
        self.goal_half = g.half_goal - g.ball_radius
        self.dive_reach = g.dive_reach if self.params.dive else 0.0
        self.reach = g.robot_radius + g.ball_radius + self.dive_reach
        self.windup = kick.windup_s
        self.v0 = kick.speed
        self.decel = 0.35  # TrialConfig.ball_deceleration, m/s^2
        self.lost = dive.fall_s + SensingConfig().opponent_delay_s  # s the keeper cannot use
        self.vmax = walk.sideways
        self.accel = walk.accel

    def arrival(self, dist: np.ndarray) -> np.ndarray:
        """Seconds from the kick command to the ball covering ``dist`` metres."""
        disc = np.maximum(self.v0 * self.v0 - 2.0 * self.decel * dist, 1e-9)
        return self.windup + (self.v0 - np.sqrt(disc)) / self.decel

    def walk(self, v: np.ndarray, t: np.ndarray, mobility: float) -> np.ndarray:
        """Furthest lateral walk in time t towards +y from lateral velocity v (m, signed)."""
        a = self.accel * mobility
        vcap = np.maximum(self.vmax * mobility, v)
        if a <= 0.0:
            return np.maximum(v, 0.0) * t
        t1 = np.minimum(t, (vcap - v) / a)
        return v * t1 + 0.5 * a * t1 * t1 + vcap * (t - t1)

    def is_lined(self, striker: np.ndarray) -> bool:
        """``terms(striker).lined`` for one pose (x, y, theta), as cheaply."""
        x, y, theta = (float(v) for v in striker)
        c, s = np.cos(theta), np.sin(theta)
        spot_x = self.mark_x - self.spot_d * c
        spot_y = self.mark_y - self.spot_d * s
        return bool(np.hypot(x - spot_x, y - spot_y) < self.params.spot_tol and c > 0.5)

    def terms(self, striker: np.ndarray) -> ShotTerms:
        """The keeper-free part of the test for (n, 3) striker poses (x, y, theta)."""
        st = np.atleast_2d(np.asarray(striker, dtype=float))
        theta = st[:, 2]
        c, s = np.cos(theta), np.sin(theta)
        spot_x = self.mark_x - self.spot_d * c
        spot_y = self.mark_y - self.spot_d * s
        lined = (np.hypot(st[:, 0] - spot_x, st[:, 1] - spot_y) < self.params.spot_tol) & (c > 0.5)
        cs = np.where(c > 0.5, c, 1.0)
        dx = self.line_x - self.mark_x
        y_s = self.mark_y + s / cs * dx
        sd_s = self.params.heading_sd * dx / (cs * cs)
        upper = self.goal_half * dx / (self.goal_x - self.mark_x)
        t = np.maximum(self.arrival(dx / cs) - self.lost, 0.0)
        sd_e = np.sqrt(sd_s * sd_s + self.params.keeper_sd**2)
        top = ndtr((upper - y_s) / sd_s)
        bottom = ndtr((-upper - y_s) / sd_s)
        return ShotTerms(lined, y_s, sd_s, sd_e, t, top, bottom, top - bottom)

    def p_given(
        self,
        terms: ShotTerms,
        y_keeper: np.ndarray,
        v_keeper: np.ndarray | float,
        mobility: float,
        dive: float = 1.0,
    ) -> np.ndarray:
        """The probability of a goal for the shots of ``terms`` against keepers at y' with v.

        ``dive``: the believed probability that the keeper dives at a shot in
        its reach (it covers ``reach`` if it does, its body and the ball if not).
        """
        v = np.asarray(v_keeper, dtype=float)
        t = terms.t
        hi = y_keeper + self.walk(v, t, mobility)
        lo = y_keeper - self.walk(-v, t, mobility)
        return self.p_between(terms, hi, lo, dive)

    def p_between(
        self, terms: ShotTerms, hi: np.ndarray, lo: np.ndarray, dive: float = 1.0
    ) -> np.ndarray:
        """``p_given`` with the keeper's furthest positions at the dive, hi and lo, given."""
        p = self._open_between(terms, hi + self.reach, lo - self.reach)
        if dive < 1.0:
            body = self.reach - self.dive_reach
            p = dive * p + (1.0 - dive) * self._open_between(terms, hi + body, lo - body)
        return np.where(terms.lined, p, 0.0)

    def _open_between(
        self, terms: ShotTerms, edge_hi: np.ndarray, edge_lo: np.ndarray
    ) -> np.ndarray:
        """P(the crossing lies between the keeper's reach and a post), either side."""
        p_left = np.maximum(terms.top - ndtr((edge_hi - terms.y_s) / terms.sd_e), 0.0)
        p_right = np.maximum(ndtr((edge_lo - terms.y_s) / terms.sd_e) - terms.bottom, 0.0)
        return p_left + p_right

    def p_goal(
        self,
        z: np.ndarray,
        v_keeper: np.ndarray | float = 0.0,
        mobility: float = 1.0,
        dive: float = 1.0,
    ) -> np.ndarray:
        """(n,) probability that the shot along each state's heading scores (0 if not lined up)."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        return self.p_given(self.terms(z[:, :3]), z[:, 4], v_keeper, mobility, dive)

    def in_reach(self, z: np.ndarray, margin: float) -> bool:
        """Whether the shot along z's heading passes within the keeper's reach plus margin."""
        y_s = float(self.terms(np.asarray(z, dtype=float)[None, :3]).y_s[0])
        return abs(y_s - float(z[4])) < self.reach + margin

    def kick_record(
        self, t_now: float, z: np.ndarray, y_keeper: float
    ) -> tuple[float, float, float, float, float] | None:
        """What a kick at ``t_now`` from state z needs for ``ShapingModel.update_reaction``.

        (the ball's arrival at the keeper's line, the shot's side of the keeper
        at ``y_keeper`` (its received y'), the full walk of mobility 1 in the
        shot's time, and y_keeper twice: then and as last seen); None when the
        keeper has no time to move.
        """
        terms = self.terms(np.asarray(z, dtype=float)[None, :3])
        t, y_s, y_k = float(terms.t[0]), float(terms.y_s[0]), float(y_keeper)
        walk = float(self.walk(np.zeros(1), terms.t, 1.0)[0])
        if walk <= 0.0:
            return None
        arrive = t_now + t + self.lost  # the ball at the keeper's line
        return (arrive, 1.0 if y_s >= y_k else -1.0, walk, y_k, y_k)

    def lined_up(self, z: np.ndarray, theta: float) -> np.ndarray:
        """``z`` (one state) with the striker moved to the kick spot for heading ``theta``."""
        out = np.array(z, dtype=float, copy=True)
        out[0] = self.mark_x - self.spot_d * math.cos(theta)
        out[1] = self.mark_y - self.spot_d * math.sin(theta)
        out[2] = theta
        return out

    def best_aim(
        self,
        z: np.ndarray,
        v_keeper: float = 0.0,
        mobility: float = 1.0,
        dive: float = 1.0,
        around: float | None = None,
        width: float = AIM_WIDTH,
    ) -> tuple[float, float]:
        """The heading whose lined-up shot is likeliest to score, and that probability.

        Over the headings that can score (inside the posts), or with ``around``
        only those within ``width`` of it; steps of ``AIM_STEP`` rad.
        """
        lim = math.atan2(self.goal_half, self.goal_x - self.mark_x)
        lo, hi = (-lim, lim) if around is None else (around - width, around + width)
        thetas = np.arange(lo, hi + 1e-9, AIM_STEP)
        states = np.tile(np.asarray(z, dtype=float), (len(thetas), 1))
        states[:, 0] = self.mark_x - self.spot_d * np.cos(thetas)
        states[:, 1] = self.mark_y - self.spot_d * np.sin(thetas)
        states[:, 2] = thetas
        p = self.p_goal(states, v_keeper, mobility, dive)
        i = int(np.argmax(p))
        return float(thetas[i]), float(p[i])
