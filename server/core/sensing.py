"""The sensing model of section 4.1: what each robot knows at a control tick.

- Own pose: the robot's self-localisation (a particle filter on the NAO). Its
  error is not white: a filter's estimate drifts and snaps back, so the error
  is a first-order autoregressive process (standard deviation
  ``own_pose_noise`` / ``own_heading_noise``, correlation time
  ``localisation_tau_s``).
- Opponent pose: the robots exchange their pose estimates over the wireless
  network, so the opponent's pose is the opponent's own estimate (its
  localisation error included), ``opponent_delay_s`` old, plus a little white
  noise (``opponent_pose_noise`` / ``opponent_heading_noise``).
- Ball: from the robot's own camera, noisy but current.
- ``full_visibility`` gives the exact, undelayed state (the paper's expert human
  goalkeeper watches the field with his own eyes).
Noise is drawn from the sensor's own generator in blocks, so the draw order, and
so the trace, depends only on the seed and the number of ticks.
"""

from __future__ import annotations

import math

import numpy as np

from server.core.geometry import wrap_angle
from server.core.types import Observation, Pose, SensingConfig, Vec2

_BLOCK = 256


class Sensor:
    """One robot's senses; also keeps the history of its own pose estimates."""

    def __init__(self, cfg: SensingConfig, control_dt: float, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.delay_ticks = 0 if cfg.full_visibility else round(cfg.opponent_delay_s / control_dt)
        self.delay_s = self.delay_ticks * control_dt
        self._rng = rng
        self._block: list[list[float]] = []
        self._i = _BLOCK
        self._a = math.exp(-control_dt / cfg.localisation_tau_s)
        self._b = math.sqrt(1.0 - self._a * self._a)
        self._err: list[float] | None = None
        self.estimates: list[Pose] = []  # own pose estimate at each tick, as broadcast

    def localise(self, true_pose: Pose) -> Pose:
        """Advance the localisation error one tick; call exactly once per tick."""
        c = self.cfg
        n = self._noise()
        sig = (c.own_pose_noise, c.own_pose_noise, c.own_heading_noise)
        if self._err is None:  # start from the stationary distribution
            self._err = [sig[i] * n[10 + i] for i in range(3)]
        else:
            a, b, e = self._a, self._b, self._err
            self._err = [a * e[i] + b * sig[i] * n[10 + i] for i in range(3)]
        e = self._err
        est = Pose(true_pose.x + e[0], true_pose.y + e[1], wrap_angle(true_pose.theta + e[2]))
        self.estimates.append(est)
        return est

    def _noise(self) -> list[float]:
        if self._i >= _BLOCK:
            self._block = self._rng.standard_normal((_BLOCK, 13)).tolist()
            self._i = 0
        row = self._block[self._i]
        self._i += 1
        return row

    def observe(
        self,
        tick: int,
        t: float,
        own: Pose,
        opponent_true: Pose,
        opponent: Sensor,
        ball: Vec2,
        ball_velocity: Vec2,
        kicked: bool,
        opponent_dived: bool,
    ) -> Observation:
        """Call after both robots' ``localise`` for this tick; ``own`` is the true pose."""
        c = self.cfg
        if c.full_visibility:
            return Observation(
                tick, t, own, opponent_true, ball, ball_velocity, kicked, opponent_dived, 0.0
            )
        n = self._block[self._i - 1]  # the row drawn by this tick's localise
        opp = opponent.estimates[max(0, tick - self.delay_ticks)]
        opp_obs = Pose(
            opp.x + c.opponent_pose_noise * n[3],
            opp.y + c.opponent_pose_noise * n[4],
            wrap_angle(opp.theta + c.opponent_heading_noise * n[5]),
        )
        ball_obs = Vec2(ball.x + c.ball_noise * n[6], ball.y + c.ball_noise * n[7])
        vel_obs = Vec2(
            ball_velocity.x + c.ball_velocity_noise * n[8],
            ball_velocity.y + c.ball_velocity_noise * n[9],
        )
        return Observation(
            tick,
            t,
            self.estimates[-1],
            opp_obs,
            ball_obs,
            vel_obs,
            kicked,
            opponent_dived,
            self.delay_s,
        )
