"""The loop over the slots compiled with numba (imported only by ``batch_loop``, and
only when numba is installed).

``slots_loop`` does for each slot whose row ``fast`` marks what ``physics_memory``
does in Python: the robots' velocities (and turn rates) into the bodies' C structs,
``nsub`` calls of ``cpSpaceStep`` through its address, the ball's rolling friction,
the state out into ``out``. The structs are read and written by raw address at the
byte offsets that ``batch_physics.BODY_LAYOUT`` probed. The GIL stays held (no
``nogil``): pymunk's collision callbacks are Python functions that ``cpSpaceStep``
calls. No ``fastmath``: numba emits plain IEEE operations (no FMA contraction), so
every value is the one the Python loop computes; ``hypot2`` is CPython 3.11's
``math.hypot`` of two values, operation for operation.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

_T27 = 134217729.0  # 2**27 + 1, Veltkamp's splitter (CPython's vector_norm)


def _load_typed(typingctx: Any, addr: Any) -> Any:
    """The double at address ``addr``."""

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        return builder.load(builder.inttoptr(args[0], ir.DoubleType().as_pointer()))

    return types.float64(types.int64), codegen


_load: Any = intrinsic(_load_typed)


def _store_typed(typingctx: Any, addr: Any, value: Any) -> Any:
    """Write the double ``value`` at address ``addr``."""

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        builder.store(args[1], builder.inttoptr(args[0], ir.DoubleType().as_pointer()))
        return context.get_dummy_value()

    return types.void(types.int64, types.float64), codegen


_store: Any = intrinsic(_store_typed)


def _call_step_typed(typingctx: Any, fn: Any, space: Any, dt: Any) -> Any:
    """``cpSpaceStep(space, dt)`` through the function's address ``fn``."""

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        voidp = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [voidp, ir.DoubleType()])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(args[1], voidp), args[2]])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.float64), codegen


_call_step: Any = intrinsic(_call_step_typed)


@njit(cache=True)
def hypot2(x: float, y: float) -> float:  # pragma: no cover - compiled
    """CPython 3.11's ``math.hypot(x, y)`` (``vector_norm`` of two values)."""
    x = abs(x)
    y = abs(y)
    if x != x or y != y:
        if math.isinf(x) or math.isinf(y):
            return math.inf
        return math.nan
    mx = x if x > y else y
    if math.isinf(mx) or mx == 0.0:
        return mx
    e = math.frexp(mx)[1]
    if e >= -1023:
        scale = math.ldexp(1.0, -e)
        csum = 1.0
        f1 = 0.0
        f2 = 0.0
        f3 = 0.0
        for v in (x, y):
            v *= scale
            t = v * _T27
            hi = t - (t - v)
            lo = v - hi
            q = hi * hi
            old = csum
            csum += q
            f1 += (old - csum) + q
            q = 2.0 * hi * lo
            old = csum
            csum += q
            f2 += (old - csum) + q
            f3 += lo * lo
        h = math.sqrt(csum - 1.0 + (f1 + f2 + f3))
        t = h * _T27
        hi = t - (t - h)
        lo = h - hi
        q = -hi * hi
        old = csum
        csum += q
        f1 += (old - csum) + q
        q = -2.0 * hi * lo
        old = csum
        csum += q
        f2 += (old - csum) + q
        q = -lo * lo
        old = csum
        csum += q
        f3 += (old - csum) + q
        q = csum - 1.0 + (f1 + f2 + f3)
        return (h + q / (2.0 * h)) / scale
    csum = 1.0
    f1 = 0.0
    for v in (x, y):
        v /= mx
        v = v * v
        old = csum
        csum += v
        f1 += (old - csum) + v
    return mx * math.sqrt(csum - 1.0 + f1)


_PI = math.pi
_TWO_PI = 2.0 * math.pi


@njit(cache=True)
def wrap_angle(a: float) -> float:  # pragma: no cover - compiled
    """``geometry.wrap_angle`` where the struct's angle is outside (-pi, pi], as the
    Python loop does (fmod is exact, so any C library gives the same value)."""
    if -_PI < a <= _PI:
        return a
    a = np.fmod(a + _PI, _TWO_PI)
    if a <= 0.0:
        a += _TWO_PI
    return a - _PI


@njit(cache=True)
def wrap_many(a: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``wrap_angle`` of each value (the check against geometry.wrap_angle)."""
    for i in range(a.shape[0]):
        out[i] = wrap_angle(a[i])


@njit(cache=True)
def hypot_many(x: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """``hypot2`` of each pair (the check against ``math.hypot`` on first use)."""
    for i in range(x.shape[0]):
        out[i] = hypot2(x[i], y[i])


@njit(cache=True)
def slots_loop(  # pragma: no cover - compiled
    step_fn: int,
    idx: np.ndarray,
    dirty: np.ndarray,
    timed: np.ndarray,
    due: np.ndarray,
    t0: np.ndarray,
    last_k: float,
    slow: np.ndarray,
    spaces: np.ndarray,
    bodies: np.ndarray,
    vx: np.ndarray,
    vy: np.ndarray,
    w: np.ndarray,
    set_w: np.ndarray,
    nsub: int,
    h: float,
    decel: float,
    offsets: np.ndarray,
    out: np.ndarray,
) -> int:
    """For each row r, slot ``idx[r]``: velocities in, the substeps, the ball's friction,
    ``out[r]`` = striker x y angle, keeper x y angle, ball x y vx vy speed; except the
    rows left to Python (``slow[r]`` set, their number returned): a slot whose next step
    is pymunk's (``dirty``) or whose timed command falls due in this tick's substeps
    (``timed`` and ``t0 + last_k >= due``, the substeps' times only growing)."""
    n_slow = 0
    ov = offsets[0]
    ov1 = ov + 8
    oa = offsets[1]
    ow = offsets[2]
    op = offsets[3]
    op1 = op + 8
    for r in range(idx.shape[0]):
        slot = idx[r]
        if dirty[slot] or (timed[slot] and t0[slot] + last_k >= due[slot]):
            slow[r] = True
            n_slow += 1
            continue
        slow[r] = False
        ms = bodies[slot, 0]
        mk = bodies[slot, 1]
        mb = bodies[slot, 2]
        if set_w[slot, 0]:
            _store(ms + ow, w[slot, 0])
        _store(ms + ov, vx[slot, 0])
        _store(ms + ov1, vy[slot, 0])
        if set_w[slot, 1]:
            _store(mk + ow, w[slot, 1])
        _store(mk + ov, vx[slot, 1])
        _store(mk + ov1, vy[slot, 1])
        space = spaces[slot]
        for _ in range(nsub):
            _call_step(step_fn, space, h)
        bvx = _load(mb + ov)
        bvy = _load(mb + ov1)
        sp = hypot2(bvx, bvy)
        if sp > 0.0:
            d = sp - decel
            f = (d if d > 0.0 else 0.0) / sp  # max(0.0, d) / sp, NaN giving 0.0 as there
            bvx = bvx * f
            bvy = bvy * f
            sp = sp * f
            _store(mb + ov, bvx)
            _store(mb + ov1, bvy)
            _store(mb + ow, 0.0)
        out[r, 0] = _load(ms + op)
        out[r, 1] = _load(ms + op1)
        out[r, 2] = wrap_angle(_load(ms + oa))
        out[r, 3] = _load(mk + op)
        out[r, 4] = _load(mk + op1)
        out[r, 5] = wrap_angle(_load(mk + oa))
        out[r, 6] = _load(mb + op)
        out[r, 7] = _load(mb + op1)
        out[r, 8] = bvx
        out[r, 9] = bvy
        out[r, 10] = sp
    return n_slow
