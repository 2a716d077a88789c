"""The batch's sensing: ``sensing.py``'s noise and observations for every slot at once."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from arena_core.batch.batch_math import _BLOCK, _COLS, _PI, _TWO_PI, _WHITE, wrap
from arena_core.types import (
    Observation,
    Pose,
    SensingConfig,
    Vec2,
)

if TYPE_CHECKING:
    from arena_core.batch.batch_trial import TrialBatch


def noise_block(
    rng: np.random.Generator,
    state: np.ndarray | None,
    a: float,
    sigma: np.ndarray,
    white_scale: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``Sensor._draw_block``: the next (64, 10) block of noise and the AR(1) state after it."""
    # Imported here: scipy.signal takes 1-2 s to import (it pulls in scipy.stats), which
    # every command that imports the batch would pay; an import once done is a lookup.
    from scipy.signal import lfilter

    n = rng.standard_normal((_BLOCK, _COLS))
    white = n[:, :_WHITE] * white_scale
    b = math.sqrt(1.0 - a * a)
    if state is None:
        state = n[0, _WHITE:] * sigma
        drive = n[1:, _WHITE:] * (b * sigma)
        tail, _ = lfilter([1.0], [1.0, -a], drive, axis=0, zi=(a * state)[None, :])
        err = np.vstack([state[None, :], tail])
    else:
        drive = n[:, _WHITE:] * (b * sigma)
        err, _ = lfilter([1.0], [1.0, -a], drive, axis=0, zi=(a * state)[None, :])
    return np.hstack([white, err]), err[-1]


class _Side:
    """One side's sensing: its settings, and each slot's generator and AR(1) state."""

    def __init__(self, n: int, cfg: SensingConfig, dt: float) -> None:
        self.exact = cfg.full_visibility
        self.delay_ticks = 0 if cfg.full_visibility else round(cfg.opponent_delay_s / dt)
        self.delay_s = self.delay_ticks * dt
        self.a = math.exp(-dt / cfg.localisation_tau_s)
        self.sigma = np.array([cfg.own_pose_noise, cfg.own_pose_noise, cfg.own_heading_noise])
        self.white_scale = np.array(
            [cfg.opponent_pose_noise] * 2
            + [cfg.opponent_heading_noise]
            + [cfg.ball_noise] * 2
            + [cfg.ball_velocity_noise] * 2
        )
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.states: list[np.ndarray | None] = [None] * n

    def start(self, slot: int, rng: np.random.Generator) -> None:
        self.rngs[slot] = rng
        self.states[slot] = None

    def draw(self, slot: int) -> np.ndarray:
        """The slot's next block of noise."""
        rng = self.rngs[slot]
        assert rng is not None
        block, self.states[slot] = noise_block(
            rng, self.states[slot], self.a, self.sigma, self.white_scale
        )
        return block


def observation_of(tb: TrialBatch, slot: int, side: int) -> Observation:
    """``slot``'s observation of this tick as the scalar core's ``Observation``
    (side 0 the striker's, 1 the keeper's), for an agent without a batched form."""
    tb.observations()
    v = tb.obs[side][slot].tolist()
    sense = tb._sides[side]
    exact = sense.exact
    t = float(v[12])
    tick = int(tb.tick[slot])
    return Observation(
        tick,
        t,
        Pose(v[0], v[1], v[2]),
        Pose(v[3], v[4], v[5]),
        Vec2(v[6], v[7]),
        Vec2(v[8], v[9]),
        v[10] != 0.0,
        v[11] != 0.0,
        0.0 if exact else sense.delay_s,
    )


def observe(tb: TrialBatch, stale: np.ndarray) -> None:
    """Sense every slot at its tick, both sides at once (free slots' rows are junk);
    the ``stale`` slots (active, not sensed at this tick yet) draw their next block
    where one begins, as ``Sensor.localise`` does."""
    ticks = tb.tick
    j = ticks % _BLOCK
    st = tb.state
    n = tb.n
    rows_n = tb._rows_n
    blocks = tb._blocks
    for slot in np.flatnonzero(stale & (j == 0)).tolist():
        for side_i, sense in enumerate(tb._sides):
            blocks[slot, side_i] = sense.draw(slot)
    own = st[:, :6].reshape(n, 2, 3)  # each side's true pose
    nz = blocks[rows_n, :, j]  # (n, 2, 10): this tick's noise of each side
    e = np.empty((n, 2, 3))
    e[:, :, :2] = own[:, :, :2] + nz[:, :, 7:9]
    a = own[:, :, 2] + nz[:, :, 9]
    e[:, :, 2] = np.where((a > -_PI) & (a <= _PI), a, wrap(a))
    exact = tb._exact_sides
    for side_i in exact:
        e[:, side_i] = own[:, side_i]
    tb._est[rows_n, :, ticks % tb._ring] = e
    k = np.maximum(ticks[:, None] - tb._delays, 0) % tb._ring
    opp = tb._est[rows_n[:, None], tb._other, k]  # (n, 2, 3): the other's estimate
    obs = tb._obs2
    obs[:, :, 0:3] = e
    obs[:, :, 3:5] = opp[:, :, :2] + nz[:, :, 0:2]
    a = np.fmod(opp[:, :, 2] + nz[:, :, 2] + _PI, _TWO_PI)
    obs[:, :, 5] = np.where(a <= 0.0, a + _TWO_PI, a) - _PI
    obs[:, :, 6:10] = st[:, None, 6:10] + nz[:, :, 3:7]
    for side_i in exact:
        other = 1 - side_i
        obs[:, side_i, 0:3] = own[:, side_i]
        obs[:, side_i, 3:6] = own[:, other]
        obs[:, side_i, 6:10] = st[:, 6:10]
    obs[:, :, 10] = (~np.isnan(tb.contact_t))[:, None]
    obs[:, 0, 11] = tb.dived
    obs[:, :, 12] = (ticks * tb.dt)[:, None]
    tb._obs_tick = np.where(tb.active, ticks, tb._obs_tick)


def sense_ended(tb: TrialBatch, slots: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Both sides' observations of trials that ended this tick, at their last tick (as
    ``PenaltyTrial.observations()`` after the outcome), before their slots start again:
    the rows ``slots`` of the arrays ``observations()`` returns (the other rows are those
    of ``observations()`` for the active slots)."""
    tb.observations()
    stale = np.zeros(tb.n, dtype=bool)
    stale[list(slots)] = True
    observe(tb, stale)
    return tb.obs
