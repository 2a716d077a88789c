"""The batch's physics: one pymunk space per trial, each stepped from Python (the
bodies read and written in their C structs where the probed layout allows, through
``arena_core.chipmunk``'s calls otherwise)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import pymunk

from arena_core import chipmunk
from arena_core.batch.batch_math import (
    _PI,
    _hypot,
    cos,
    get_angle,
    get_position,
    get_velocity,
    set_angular_velocity,
    set_velocity,
    sin,
)
from arena_core.geometry import wrap_angle

if TYPE_CHECKING:
    from arena_core.batch.batch_trial import TrialBatch


def _body_layout() -> tuple[int, int, int, int] | None:
    """Where a cpBody keeps, in doubles: the velocity, the angle, the angular velocity and
    the position as ``cpBodyGetPosition`` reads it (the body's transform); None if the
    pinned pymunk's layout is not the one found here (then every read goes through
    ``arena_core.chipmunk``). Written as ``cpBodySetVelocity`` does but for the wake-up,
    which a space that never sleeps (ours) does not need."""
    if not chipmunk.FAST:
        return None
    try:
        from pymunk._chipmunk import ffi, lib

        body = pymunk.Body(5.2, float("inf"))
        body.position = (1.25, 2.5)
        body.velocity = (3.75, 4.125)
        body.angle = 0.3125
        body.angular_velocity = 0.6875
        m = memoryview(ffi.buffer(ffi.cast("char *", body._body), _BODY_BYTES)).cast("d")
        found: list[Any] = m.tolist()
        v, a, w = found.index(3.75), found.index(0.3125), found.index(0.6875)
        m[v], m[v + 1], m[a], m[w] = -0.5, 0.75, 0.125, -0.25
        got = lib.cpBodyGetVelocity(body._body)
        if (got.x, got.y, lib.cpBodyGetAngle(body._body)) != (-0.5, 0.75, 0.125):
            return None
        if lib.cpBodyGetAngularVelocity(body._body) != -0.25:
            return None
        values = m.tolist()
        for p in range(len(values) - 1, 0, -1):  # the transform's tx, ty come last
            if values[p - 1 : p + 1] == [1.25, 2.5]:
                m[p - 1], m[p] = 9.5, -8.5
                q = lib.cpBodyGetPosition(body._body)
                return (v, a, w, p - 1) if (q.x, q.y) == (9.5, -8.5) else None
    except (ImportError, AttributeError, ValueError, TypeError):  # pragma: no cover
        return None
    return None  # pragma: no cover


_BODY_BYTES = 8 * 24
BODY_LAYOUT = _body_layout()


def _body_memory(body: pymunk.Body) -> Any:
    """The body's C struct as doubles (``BODY_LAYOUT``'s offsets), or None."""
    if BODY_LAYOUT is None:
        return None
    from pymunk._chipmunk import ffi

    return memoryview(ffi.buffer(ffi.cast("char *", body._body), _BODY_BYTES)).cast("d")


_step_c: Any = chipmunk._lib.cpSpaceStep if chipmunk.FAST else None


def pose_of(h: object) -> tuple[float, float, float]:
    p = get_position(h)
    a = get_angle(h)
    return (p.x, p.y, a if -_PI < a <= _PI else wrap_angle(a))


def physics_memory(
    tb: TrialBatch,
    idx: np.ndarray,
    vxl: list[list[float]],
    vyl: list[list[float]],
    wl: list[list[float]],
    swl: list[list[bool]],
    timed: list[bool],
    t0: np.ndarray,
    extend: Callable[[tuple[float, ...]], None],
) -> None:
    """``_physics_calls`` with the bodies read and written in their memory."""
    assert BODY_LAYOUT is not None
    V, A, W, P = BODY_LAYOUT
    V1, P1 = V + 1, P + 1
    h = tb._h
    nsub = tb._substeps
    decel = tb._decel
    step_c = _step_c
    slots = tb.slots
    dirty = tb.dirty
    was_dirty = dirty.tolist()
    for slot in idx.tolist():
        s = slots[slot]
        assert s is not None
        ms, mk, mb = s.ms, s.mk, s.mb
        vx, vy, sw = vxl[slot], vyl[slot], swl[slot]
        if sw[0]:
            ms[W] = wl[slot][0]
        ms[V] = vx[0]
        ms[V1] = vy[0]
        if sw[1]:
            mk[W] = wl[slot][1]
        mk[V] = vx[1]
        mk[V1] = vy[1]
        if timed[slot]:
            start = float(t0[slot])
            step = s.step
            for k in range(nsub):
                tb._timed_commands(slot, s, start + k * h)
                step(h)
            dirty[slot] = True
        elif was_dirty[slot]:
            step = s.step
            for _ in range(nsub):
                step(h)
            dirty[slot] = False
        else:
            ptr = s.ptr
            for _ in range(nsub):
                step_c(ptr, h)
        bvx = mb[V]
        bvy = mb[V1]
        sp = _hypot(bvx, bvy)
        if sp > 0.0:
            f = max(0.0, sp - decel) / sp
            bvx, bvy, sp = bvx * f, bvy * f, sp * f
            mb[V] = bvx
            mb[V1] = bvy
            mb[W] = 0.0
        a = ms[A]
        b = mk[A]
        extend(
            (
                ms[P],
                ms[P1],
                a if -_PI < a <= _PI else wrap_angle(a),
                mk[P],
                mk[P1],
                b if -_PI < b <= _PI else wrap_angle(b),
                mb[P],
                mb[P1],
                bvx,
                bvy,
                sp,
            )
        )


def physics_rows(
    tb: TrialBatch,
    idx: np.ndarray,
    rows: np.ndarray,
    vel_x: np.ndarray,
    vel_y: np.ndarray,
    w: np.ndarray,
    set_w: np.ndarray,
    t0: np.ndarray,
    out: np.ndarray,
) -> None:
    """``physics_memory`` for the rows ``rows`` of ``idx`` (the slots the compiled loop
    leaves to Python: a timed command due, a step through pymunk) into ``out``; the
    next tick goes through pymunk again if the space says so (a leg added)."""
    from arena_core.batch.batch_loop import needs_pymunk

    assert BODY_LAYOUT is not None
    V, A, W, P = BODY_LAYOUT
    V1, P1 = V + 1, P + 1
    h = tb._h
    nsub = tb._substeps
    decel = tb._decel
    dirty = tb.dirty
    for r in rows.tolist():
        slot = int(idx[r])
        s = tb.slots[slot]
        assert s is not None
        ms, mk, mb = s.ms, s.mk, s.mb
        if set_w[slot, 0]:
            ms[W] = float(w[slot, 0])
        ms[V] = float(vel_x[slot, 0])
        ms[V1] = float(vel_y[slot, 0])
        if set_w[slot, 1]:
            mk[W] = float(w[slot, 1])
        mk[V] = float(vel_x[slot, 1])
        mk[V1] = float(vel_y[slot, 1])
        step = s.step
        if tb.timed[slot]:
            start = float(t0[slot])
            for k in range(nsub):
                tb._timed_commands(slot, s, start + k * h)
                step(h)
        else:
            for _ in range(nsub):
                step(h)
        dirty[slot] = needs_pymunk(s.bodies.space)  # a leg added in the last substep
        bvx = mb[V]
        bvy = mb[V1]
        sp = _hypot(bvx, bvy)
        if sp > 0.0:
            f = max(0.0, sp - decel) / sp
            bvx, bvy, sp = bvx * f, bvy * f, sp * f
            mb[V] = bvx
            mb[V1] = bvy
            mb[W] = 0.0
        a = ms[A]
        b = mk[A]
        out[r] = (
            ms[P],
            ms[P1],
            a if -_PI < a <= _PI else wrap_angle(a),
            mk[P],
            mk[P1],
            b if -_PI < b <= _PI else wrap_angle(b),
            mb[P],
            mb[P1],
            bvx,
            bvy,
            sp,
        )


def physics_calls(
    tb: TrialBatch,
    idx: np.ndarray,
    vxl: list[list[float]],
    vyl: list[list[float]],
    wl: list[list[float]],
    swl: list[list[bool]],
    timed: list[bool],
    t0: np.ndarray,
    extend: Callable[[tuple[float, ...]], None],
) -> None:
    """Per slot: the robots' velocities, the substeps, the ball's rolling friction,
    the new state (through ``arena_core.chipmunk``'s calls)."""
    h = tb._h
    nsub = tb._substeps
    decel = tb._decel
    step_c = _step_c
    slots = tb.slots
    dirty = tb.dirty
    was_dirty = dirty.tolist()
    for slot in idx.tolist():
        s = slots[slot]
        assert s is not None
        hs, hk, hb = s.hs, s.hk, s.hb
        vx, vy, sw = vxl[slot], vyl[slot], swl[slot]
        if sw[0]:
            set_angular_velocity(hs, wl[slot][0])
        set_velocity(hs, (vx[0], vy[0]))
        if sw[1]:
            set_angular_velocity(hk, wl[slot][1])
        set_velocity(hk, (vx[1], vy[1]))
        if timed[slot]:
            start = float(t0[slot])
            step = s.step
            for k in range(nsub):
                tb._timed_commands(slot, s, start + k * h)
                step(h)
            dirty[slot] = True  # a leg may have been added: next tick through pymunk again
        elif was_dirty[slot] or step_c is None:
            step = s.step
            for _ in range(nsub):
                step(h)
            dirty[slot] = False
        else:
            ptr = s.ptr
            for _ in range(nsub):
                step_c(ptr, h)
        bv = get_velocity(hb)
        bvx, bvy = bv.x, bv.y
        sp = _hypot(bvx, bvy)
        if sp > 0.0:
            f = max(0.0, sp - decel) / sp
            bvx, bvy, sp = bvx * f, bvy * f, sp * f
            set_velocity(hb, (bvx, bvy))
            set_angular_velocity(hb, 0.0)
        p = get_position(hs)
        a = get_angle(hs)
        q = get_position(hk)
        b = get_angle(hk)
        bp = get_position(hb)
        extend(
            (
                p.x,
                p.y,
                a if -_PI < a <= _PI else wrap_angle(a),
                q.x,
                q.y,
                b if -_PI < b <= _PI else wrap_angle(b),
                bp.x,
                bp.y,
                bvx,
                bvy,
                sp,
            )
        )


def walk_drive(
    tb: TrialBatch, heading: np.ndarray, a: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``Walk.drive`` of both robots of every slot: ``heading`` (n, 2), ``a`` (n, 2, 5).

    Returns the field-frame velocities x and y, the turn rates and where the turn
    rate is written (as ``Walk.drive`` writes it), each (n, 2)."""
    dx, dy, dth = a[:, :, 0], a[:, :, 1], a[:, :, 2]
    scale = tb._scale
    scale[:, :, 0] = np.where(dx >= 0.0, tb._fwd, tb._back)
    target = a[:, :, :3] * scale  # dx * (forward or backward), dy * sideways, dth * turn
    n = dx * dx + dy * dy + dth * dth
    big = n > 1.0
    if big.any():
        rr = 1.0 / np.sqrt(np.where(big, n, 1.0))
        target = np.where(big[:, :, None], target * rr[:, :, None], target)
    walk = tb.walk
    up = walk + tb._accel
    down = walk - tb._accel
    v = np.where(
        walk < target, np.where(up > target, target, up), np.where(down < target, target, down)
    )
    frozen = tb.frozen
    if frozen.any():
        v[frozen] = 0.0
    w = v[:, :, 2]
    set_w = (w != walk[:, :, 2]) | (w != 0.0)
    walk[:] = v
    vx, vy = v[:, :, 0], v[:, :, 1]
    c, s = cos(heading), sin(heading)
    return c * vx - s * vy, s * vx + c * vy, w.copy(), set_w
