"""Which loop over the slots the batch runs: numba's compiled one or Python's.

``ARENA_BATCH_LOOP`` chooses, read when a ``TrialBatch`` is built: ``auto`` (the
default: compiled when numba imports, the checks below pass and the bodies' layout was
probed; Python otherwise), ``python`` (the Python loop always) or ``numba`` (compiled,
or an error saying why not). The compiled loop is built once a process, on first use
(numba caches the machine code in ``__pycache__``, so later processes load it), and
checked before it is used: its ``hypot`` must give ``math.hypot``'s value for each of
12 000 pairs (ball speeds, wide exponents, zeros, subnormals, infinities, NaN) and its
``wrap_angle`` geometry's for 12 000 angles. Both loops give the same traces bit for bit
(tests/core/test_batch_loop.py compares them state for state every tick;
tests/core/test_batch.py passes with either, ``ARENA_BATCH_LOOP=python`` for Python's).
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

import numpy as np

from arena_core import chipmunk
from arena_core.batch.batch_physics import physics_rows
from arena_core.geometry import wrap_angle

if TYPE_CHECKING:
    from arena_core.batch.batch_trial import TrialBatch

ENV = "ARENA_BATCH_LOOP"
MODES = ("auto", "python", "numba")


class _Built:
    """The compiled loop of this process, once tried."""

    tried = False
    kernel: Any = None
    step_fn = 0
    why_not = ""  # why there is no compiled loop
    calls = 0  # compiled calls made (tests check the path is taken)


def wanted() -> str:
    """The loop ``ARENA_BATCH_LOOP`` asks for (``auto`` when unset)."""
    mode = os.environ.get(ENV, "auto").strip().lower() or "auto"
    if mode not in MODES:
        raise ValueError(f"{ENV} is one of {', '.join(MODES)}, not {mode!r}")
    return mode


def _check_pairs() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(24)
    k = 4096
    x = np.concatenate(
        (
            rng.uniform(-30.0, 30.0, k),
            rng.uniform(-1.0, 1.0, k) * 10.0 ** rng.uniform(-320.0, 308.0, k),
            rng.uniform(-1e-6, 1e-6, k),
            [0.0, -0.0, 5e-324, 1e-310, math.inf, -math.inf, math.nan, 3.0, 1.7976931348623157e308],
        )
    )
    y = np.concatenate(
        (
            rng.uniform(-30.0, 30.0, k),
            rng.uniform(-1.0, 1.0, k) * 10.0 ** rng.uniform(-320.0, 308.0, k),
            rng.uniform(-30.0, 30.0, k),
            [0.0, 0.0, 5e-324, 2e-308, math.nan, 2.0, 1.0, 4.0, 1.7976931348623157e308],
        )
    )
    return x, y


def _build() -> None:
    _Built.tried = True
    try:
        from arena_core.batch import batch_jit
    except ImportError as e:
        _Built.why_not = f"numba is not installed ({e})"
        return
    from pymunk._chipmunk import ffi, lib

    x, y = _check_pairs()
    got = np.empty_like(x)
    batch_jit.hypot_many(x, y, got)
    want = [math.hypot(a, b) for a, b in zip(x.tolist(), y.tolist(), strict=True)]
    if [repr(v) for v in got.tolist()] != [repr(v) for v in want]:
        _Built.why_not = "the compiled hypot differs from math.hypot on this Python"
        return
    a = np.concatenate((x * 0.7, [math.pi, -math.pi, 3 * math.pi, -1e-17, 1e-300, 7.0]))
    a = a[np.isfinite(a)]  # math.fmod refuses infinities (an angle never is one)
    wrapped = np.empty_like(a)
    batch_jit.wrap_many(a, wrapped)
    want = [v if -math.pi < v <= math.pi else wrap_angle(v) for v in a.tolist()]
    if [repr(v) for v in wrapped.tolist()] != [repr(v) for v in want]:
        _Built.why_not = "the compiled wrap_angle differs from geometry.wrap_angle"
        return
    _Built.step_fn = int(ffi.cast("uintptr_t", ffi.addressof(lib, "cpSpaceStep")))
    _Built.kernel = batch_jit.slots_loop
    _run_empty()


def _run_empty() -> None:
    """Compile (or load) the loop's one signature with no slot to step."""
    z = np.zeros((1, 2))
    f = np.zeros(1)
    b = np.zeros(1, dtype=np.bool_)
    _Built.kernel(
        _Built.step_fn,
        np.zeros(0, dtype=np.int64),
        b,
        b,
        f,
        f,
        0.01,
        b,
        np.zeros(1, dtype=np.int64),
        np.zeros((1, 3), dtype=np.int64),
        z,
        z,
        z,
        np.zeros((1, 2), dtype=np.bool_),
        2,
        0.01,
        0.0,
        np.zeros(4, dtype=np.int64),
        np.zeros((1, 11)),
    )


def compiled(body_layout: tuple[int, int, int, int] | None) -> bool:
    """Whether a batch built now runs the compiled loop (building it on first use)."""
    mode = wanted()
    if mode == "python":
        return False
    if body_layout is None or not chipmunk.FAST:
        why = "pymunk's cffi binding or its bodies' layout was not found"
    else:
        if not _Built.tried:
            _build()
        if _Built.kernel is not None:
            return True
        why = _Built.why_not
    if mode == "numba":
        raise RuntimeError(f"{ENV}=numba, but there is no compiled loop: {why}")
    return False


def prepare_loop() -> str:
    """Build (or load) the compiled loop now, as the first ``TrialBatch`` would, and say
    which loop a batch built now runs: ``"numba"`` or ``"python"``."""
    from arena_core.batch.batch_physics import BODY_LAYOUT  # as patched, in tests

    return "numba" if compiled(BODY_LAYOUT) else "python"


def loop_kind() -> dict[str, object]:
    """What this process's compiled loop is: built or not, why not, the calls made (the
    build's time: time ``prepare_loop()``, as benchmarks/bench_batch_spaces.py does)."""
    return {
        "tried": _Built.tried,
        "compiled": _Built.kernel is not None,
        "why_not": _Built.why_not,
        "calls": _Built.calls,
    }


def needs_pymunk(space: Any) -> bool:
    """Whether ``space``'s next step must be pymunk's ``Space.step`` (``chipmunk.stepper``'s
    test: bodies to check, additions or removals deferred, post-step callbacks)."""
    return bool(
        space._bodies_to_check
        or space._add_later
        or space._remove_later
        or space._removed_shapes
        or space._post_step_callbacks
    )


def addresses(tb: TrialBatch, slot: int) -> None:
    """Record ``slot``'s space and bodies by address, for the compiled loop."""
    from pymunk._chipmunk import ffi

    s = tb.slots[slot]
    assert s is not None
    b = s.bodies
    tb._space_at[slot] = int(ffi.cast("uintptr_t", b.space._space))
    for i, body in enumerate((b.striker, b.keeper, b.ball)):
        tb._body_at[slot, i] = int(ffi.cast("uintptr_t", body._body))


def physics_compiled(
    tb: TrialBatch,
    idx: np.ndarray,
    vel_x: np.ndarray,
    vel_y: np.ndarray,
    w: np.ndarray,
    set_w: np.ndarray,
    t0: np.ndarray,
) -> np.ndarray:
    """The new (m, 11) state of the slots ``idx``: the compiled loop for the slots that
    step straight through ``cpSpaceStep``, Python's for the rest (a timed command due
    between the substeps, a step that pymunk's own ``Space.step`` must take)."""
    out = np.empty((idx.size, 11))
    slow = np.empty(idx.size, dtype=np.bool_)
    n_slow = _Built.kernel(
        _Built.step_fn,
        idx,
        tb.dirty,
        tb.timed,
        tb._due,
        t0,
        (tb._substeps - 1) * tb._h,
        slow,
        tb._space_at,
        tb._body_at,
        vel_x,
        vel_y,
        w,
        set_w,
        tb._substeps,
        tb._h,
        tb._decel,
        tb._byte_layout,
        out,
    )
    _Built.calls += 1
    if n_slow:
        physics_rows(tb, idx, np.flatnonzero(slow), vel_x, vel_y, w, set_w, t0, out)
    return out
