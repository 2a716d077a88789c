"""Cheap reads and writes of pymunk bodies for the tick loop.

pymunk's properties are Python code around Chipmunk's C functions: a read of
``body.position`` costs about 0.5 us (it builds a ``Vec2d``) and every write
goes through a ``__setattr__`` override, and ``Space.step`` adds bookkeeping
for shapes added or removed during a step. The tick loop makes a dozen such
calls per control tick, which was a quarter of a trial's cost. This module
calls the same Chipmunk functions through pymunk's own cffi binding
(``pymunk._chipmunk``), three times cheaper per call.

That binding is not pymunk's public API. pymunk is pinned (constraints.txt);
should a release move these names, ``FAST`` turns False and every function
here falls back to the public properties, with the same results
(tests/core/test_chipmunk.py checks both paths against each other).

Handles: ``handle(body)`` gives what the getters and setters take (the C body
pointer on the fast path, the ``pymunk.Body`` itself otherwise). Positions and
velocities come back as objects with ``.x`` and ``.y`` in the field frame.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import pymunk


class XY(Protocol):
    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...


try:
    from pymunk._chipmunk import lib as _lib

    _PROBE = pymunk.Body(1.0, 1.0)
    FAST = all(
        hasattr(_lib, name)
        for name in (
            "cpBodyGetPosition",
            "cpBodyGetAngle",
            "cpBodyGetVelocity",
            "cpBodySetVelocity",
            "cpBodySetAngularVelocity",
            "cpSpaceStep",
        )
    ) and hasattr(_PROBE, "_body")
    del _PROBE
except ImportError:  # pragma: no cover - only with a pymunk that moved its binding
    FAST = False


def handle(body: pymunk.Body) -> Any:
    """What the functions below take for ``body``."""
    return body._body if FAST else body


def _py_position(b: pymunk.Body) -> XY:
    return b.position


def _py_angle(b: pymunk.Body) -> float:
    return float(b.angle)


def _py_velocity(b: pymunk.Body) -> XY:
    return b.velocity


def _py_set_velocity(b: pymunk.Body, v: tuple[float, float]) -> None:
    b.velocity = v


def _py_set_angular_velocity(b: pymunk.Body, w: float) -> None:
    b.angular_velocity = w


get_position: Callable[[Any], XY]
get_angle: Callable[[Any], float]
get_velocity: Callable[[Any], XY]
set_velocity: Callable[[Any, tuple[float, float]], None]
set_angular_velocity: Callable[[Any, float], None]

if FAST:
    get_position = _lib.cpBodyGetPosition
    get_angle = _lib.cpBodyGetAngle
    get_velocity = _lib.cpBodyGetVelocity
    set_velocity = _lib.cpBodySetVelocity
    set_angular_velocity = _lib.cpBodySetAngularVelocity
else:  # pragma: no cover - exercised by tests/core/test_chipmunk.py through the _py_ names
    get_position = _py_position
    get_angle = _py_angle
    get_velocity = _py_velocity
    set_velocity = _py_set_velocity
    set_angular_velocity = _py_set_angular_velocity


def stepper(space: pymunk.Space) -> Callable[[float], None]:
    """A ``step(dt)`` for ``space``, the same as ``space.step`` for the trial's worlds.

    The fast path calls ``cpSpaceStep`` itself and is taken only when pymunk has
    nothing to do around the step: no bodies waiting for their first-step check,
    no additions or removals deferred from a callback, no post-step callbacks.
    Otherwise (the first step after a shape is added, for example) it is
    ``space.step``. Contact callbacks run either way; they must not add to or
    remove from the space (the trial's only note what happened).
    """
    if not FAST:
        return space.step
    ptr = space._space
    step_c = _lib.cpSpaceStep
    # pymunk clears these containers in place and never rebinds them.
    checks, add_later = space._bodies_to_check, space._add_later
    remove_later, removed = space._remove_later, space._removed_shapes
    post_step = space._post_step_callbacks
    step_py = space.step

    def step(dt: float) -> None:
        if checks or add_later or remove_later or removed or post_step:
            step_py(dt)
        else:
            step_c(ptr, dt)

    return step
