"""The sensing model of section 4.1: what each robot knows at a control tick.

- Own pose: the robot's self-localisation (a particle filter on the NAO), so the
  true pose plus Gaussian noise.
- Opponent pose: the robots exchange their pose estimates over the wireless
  network, so the opponent's pose arrives ``opponent_delay_s`` late, with the
  opponent's own estimation noise on it.
- Ball: from the robot's own camera, noisy but current.
- ``full_visibility`` gives the exact, undelayed state (the paper's expert human
  goalkeeper watches the field with his own eyes).
Noise is drawn from the sensor's own generator in blocks, so the draw order, and
so the trace, depends only on the seed and the number of ticks.
"""

from __future__ import annotations

import numpy as np

from server.core.geometry import wrap_angle
from server.core.types import Observation, Pose, SensingConfig, Vec2

_BLOCK = 256


class Sensor:
    def __init__(self, cfg: SensingConfig, control_dt: float, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.delay_ticks = 0 if cfg.full_visibility else round(cfg.opponent_delay_s / control_dt)
        self.delay_s = self.delay_ticks * control_dt
        self._rng = rng
        self._block: list[list[float]] = []
        self._i = _BLOCK

    def _noise(self) -> list[float]:
        if self._i >= _BLOCK:
            self._block = self._rng.standard_normal((_BLOCK, 10)).tolist()
            self._i = 0
        row = self._block[self._i]
        self._i += 1
        return row

    def observe(
        self,
        tick: int,
        t: float,
        own: Pose,
        opponent_history: list[Pose],
        ball: Vec2,
        ball_velocity: Vec2,
        kicked: bool,
        opponent_dived: bool,
    ) -> Observation:
        """``opponent_history[k]`` is the opponent's true pose at tick k (k <= tick)."""
        opp = opponent_history[max(0, tick - self.delay_ticks)]
        c = self.cfg
        if c.full_visibility:
            return Observation(tick, t, own, opp, ball, ball_velocity, kicked, opponent_dived, 0.0)
        n = self._noise()
        own_obs = Pose(
            own.x + c.own_pose_noise * n[0],
            own.y + c.own_pose_noise * n[1],
            wrap_angle(own.theta + c.own_heading_noise * n[2]),
        )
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
            tick, t, own_obs, opp_obs, ball_obs, vel_obs, kicked, opponent_dived, self.delay_s
        )
