"""The batch's referee and trace: d*, the judgement of every slot, the trace rows."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from arena_core.batch.batch_math import _MIN_COS, cos, hypot, tan
from arena_core.trace import WIDTH, Trace
from arena_core.types import (
    Event,
)

if TYPE_CHECKING:
    from arena_core.batch.batch_trial import BatchPlayed, TrialBatch, _Slot


def d_star1(s: tuple[float, float, float], k: tuple[float, float, float], line_x: float) -> float:
    sx, sy, theta = s
    if math.cos(theta) <= _MIN_COS:
        return math.nan
    return math.hypot(k[0] - line_x, k[1] - (sy + math.tan(theta) * (line_x - sx)))


def d_star(s: np.ndarray, k: np.ndarray, line_x: float) -> np.ndarray:
    """``metrics.d_star`` of each row, NaN where undefined."""
    theta = s[:, 2]
    d = hypot(k[:, 0] - line_x, k[:, 1] - (s[:, 1] + tan(theta) * (line_x - s[:, 0])))
    return np.where(cos(theta) <= _MIN_COS, np.nan, d)


_INT_COLUMNS = (15, 16, 20, 21)  # kick and dive of both actions


def trace_of(rows: np.ndarray, s: _Slot) -> Trace:
    """The rows as ``Trace.flat`` holds them: ints where the core writes ints, None for
    an undefined d*."""
    n = rows.shape[0]
    flat: list[Any] = rows.ravel().tolist()
    flat[0::WIDTH] = range(n)
    for c in _INT_COLUMNS:
        flat[c::WIDTH] = rows[:, c].astype(np.int64).tolist()
    for i in np.flatnonzero(np.isnan(rows[:, 42])).tolist():
        flat[i * WIDTH + 42] = None
    return Trace(flat, s.events, s.annotations)


def write_rows(
    tb: TrialBatch,
    idx: np.ndarray,
    sel: Any,
    ticks: np.ndarray,
    t0: np.ndarray,
    st: np.ndarray,
    sa: np.ndarray,
    ka: np.ndarray,
) -> None:
    need = int(ticks[sel].max()) + 1
    cap = tb._rows.shape[1]
    if need > cap:
        grown = np.zeros((tb.n, max(need, 2 * cap), WIDTH))
        grown[:, :cap] = tb._rows
        tb._rows = grown
    row = tb._row
    row[:, 0] = ticks
    row[:, 1] = t0
    row[:, 2:12] = st
    row[:, 12:17] = sa
    row[:, 17:22] = ka
    row[:, 22:32] = tb.obs[0][:, :10]
    row[:, 32:42] = tb.obs[1][:, :10]
    row[:, 42] = tb.last_d_star
    tb._rows[idx, ticks[idx]] = row[idx]


def judge(
    tb: TrialBatch, idx: np.ndarray, t: np.ndarray, bx: np.ndarray, by: np.ndarray, sp: np.ndarray
) -> list[BatchPlayed]:
    """``Referee.judge`` for every slot: the arrays find the slots with a decision,
    the slot's own referee gives it."""
    cfg = tb.config
    contact = tb.contact_t[idx]
    kicked = ~np.isnan(contact)
    aby = np.abs(by)
    decided = (bx > tb._ref_line) & (aby < tb._half_goal)
    decided |= (
        (aby > tb._half_width)
        | (bx < tb._back_x)
        | (bx > tb._far)
        | ((bx > tb._goal_x) & (aby >= tb._half_goal))
    )
    since = t - contact
    decided |= kicked & (
        ((since > 0.1) & (sp < cfg.ball_rest_speed)) | (since > cfg.settle_limit_s)
    )
    decided |= ~kicked & ~tb.kick_commanded[idx] & (t >= cfg.time_limit_s)
    ended: list[BatchPlayed] = []
    for i in np.flatnonzero(decided).tolist():
        slot = int(idx[i])
        s = tb.slots[slot]
        assert s is not None
        tt = float(t[i])
        outcome = s.referee.judge(tt, float(bx[i]), float(by[i]), float(sp[i]))
        if outcome is None:  # pragma: no cover - the arrays and the referee disagree
            raise RuntimeError(f"slot {slot}: the batch's referee and the core's disagree")
        detail: dict[str, object] = {"outcome": outcome.value, "reason": s.referee.reason}
        s.events.append(Event(int(tb.tick[slot]), tt, "outcome", detail))
        ended.append(tb._finish(slot, s, tt))
    return ended


def keeper_touch(tb: TrialBatch, slot: int) -> Callable[..., None]:
    def on_touch(arbiter: object, space: object, data: object) -> None:
        s = tb.slots[slot]
        if s is None:
            return
        r = s.referee
        if r.contact_t is not None and not r.keeper_touched:
            r.keeper_touched = True
            tick = int(tb.tick[slot])
            s.events.append(Event(tick, tick * tb.dt, "keeper_touch", {}))

    return on_touch


def post_hit(tb: TrialBatch, slot: int) -> Callable[..., None]:
    def on_post(arbiter: object, space: object, data: object) -> None:
        s = tb.slots[slot]
        if s is None:
            return
        if not s.referee.post_hit:
            s.referee.post_hit = True
            tick = int(tb.tick[slot])
            s.events.append(Event(tick, tick * tb.dt, "post", {}))

    return on_post
