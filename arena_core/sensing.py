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
Noise is drawn from the sensor's own generator in blocks of ticks, so the draw
order, and so the trace, depends only on the seed and the number of ticks.
"""

from __future__ import annotations

import math
from itertools import accumulate
from typing import Any

import numpy as np

from arena_core.geometry import wrap_angle
from arena_core.types import Observation, Pose, SensingConfig, Vec2

_BLOCK = 64
_PI = math.pi
_TWO_PI = 2.0 * math.pi
_fmod = math.fmod
# ``tuple.__new__(Pose, (x, y, theta))`` builds the same NamedTuple as
# ``Pose(x, y, theta)`` without the Python-level ``__new__``: half the cost, and
# the sensors build five per robot per tick.
_new: Any = tuple.__new__
wrap = wrap_angle
_WHITE = 7  # opponent x, y, theta; ball x, y; ball vx, vy
_COLS = _WHITE + 3  # then the own pose's AR(1) error: x, y, theta


def ar1_filter(drive: np.ndarray, a: float, state: np.ndarray) -> np.ndarray:
    """The AR(1) recursion ``e[i] = drive[i] + a * e[i-1]`` down each column, ``e[-1] = state``.

    Bit for bit what ``scipy.signal.lfilter([1.0], [1.0, -a], drive, axis=0,
    zi=a * state)`` gives (its direct form II transposed computes the same sum in
    the same order for a first-order filter; tests/core/test_sensing_filter.py
    checks them equal on random blocks), without importing ``scipy.signal``: that
    import took 1-2 s of every process that senses (it pulls in ``scipy.stats``),
    and for 64 rows this loop costs a few tenths of a microsecond a tick more.
    """

    def step(prev: float, x: float) -> float:
        return x + a * prev

    columns = [
        list(accumulate(col, step, initial=s))[1:]
        for col, s in zip(drive.T.tolist(), state.tolist(), strict=True)
    ]
    return np.array(columns, dtype=float).reshape(len(columns), drive.shape[0]).T


class Sensor:
    """One robot's senses; also keeps the history of its own pose estimates."""

    def __init__(self, cfg: SensingConfig, control_dt: float, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.delay_ticks = 0 if cfg.full_visibility else round(cfg.opponent_delay_s / control_dt)
        self.delay_s = self.delay_ticks * control_dt
        self._rng = rng
        self._a = math.exp(-control_dt / cfg.localisation_tau_s)
        self._sigma = np.array([cfg.own_pose_noise, cfg.own_pose_noise, cfg.own_heading_noise])
        self._white_scale = np.array(
            [cfg.opponent_pose_noise] * 2
            + [cfg.opponent_heading_noise]
            + [cfg.ball_noise] * 2
            + [cfg.ball_velocity_noise] * 2
        )
        self._state: np.ndarray | None = None  # the AR(1) filter's state between blocks
        # A block of noise as one flat list, _COLS floats per tick, and the offset of
        # this tick's row. Flat, because a list per row would be 256 objects per block
        # for the garbage collector to track (its collections showed up as a tenth of
        # a trial's cost); the estimates are flat for the same reason.
        self._block: list[float] = []
        self._j = _BLOCK * _COLS
        self._exact = cfg.full_visibility
        self._est: list[float] = []  # own pose estimates so far, as broadcast: x, y, theta per tick

    def _draw_block(self) -> None:
        n = self._rng.standard_normal((_BLOCK, _COLS))
        white = n[:, :_WHITE] * self._white_scale
        a = self._a
        b = math.sqrt(1.0 - a * a)
        if self._state is None:  # start in the stationary distribution
            self._state = n[0, _WHITE:] * self._sigma
            drive = n[1:, _WHITE:] * (b * self._sigma)
            tail = ar1_filter(drive, a, self._state)
            err = np.vstack([self._state[None, :], tail])
        else:
            drive = n[:, _WHITE:] * (b * self._sigma)
            err = ar1_filter(drive, a, self._state)
        self._state = err[-1]
        self._block = np.hstack([white, err]).ravel().tolist()

    def localise(self, true_pose: Pose) -> Pose:
        """This tick's own pose estimate; call exactly once per tick, before ``observe``."""
        j = self._j + _COLS
        if j >= _BLOCK * _COLS:
            self._draw_block()
            j = 0
        self._j = j
        if self._exact:
            est = true_pose
        else:
            n = self._block
            x, y, a = true_pose
            a += n[j + 9]
            est = _new(Pose, (x + n[j + 7], y + n[j + 8], a if -_PI < a <= _PI else wrap(a)))
        self._est.extend(est)
        return est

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
        if self._exact:
            return _new(
                Observation,
                (tick, t, own, opponent_true, ball, ball_velocity, kicked, opponent_dived, 0.0),
            )
        n = self._block
        j = self._j
        e = self._est
        k = 3 * (tick - self.delay_ticks)
        if k < 0:
            k = 0
        a = _fmod(opponent._est[k + 2] + n[j + 2] + _PI, _TWO_PI)  # wrap_angle, inlined
        if a <= 0.0:
            a += _TWO_PI
        return _new(
            Observation,
            (
                tick,
                t,
                _new(Pose, (e[-3], e[-2], e[-1])),
                _new(Pose, (opponent._est[k] + n[j], opponent._est[k + 1] + n[j + 1], a - _PI)),
                _new(Vec2, (ball[0] + n[j + 3], ball[1] + n[j + 4])),
                _new(Vec2, (ball_velocity[0] + n[j + 5], ball_velocity[1] + n[j + 6])),
                kicked,
                opponent_dived,
                self.delay_s,
            ),
        )
