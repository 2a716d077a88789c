"""The tick loop's direct Chipmunk calls give what pymunk's public API gives."""

from __future__ import annotations

import numpy as np
import pymunk
import pytest

from arena_core import chipmunk
from arena_core.field import build_field
from arena_core.geometry import DEFAULT_GEOMETRY


def _drive(use_fast: bool, seed: int) -> list[tuple[float, float, float]]:
    """Push both robots with random velocities for 200 substeps; the bodies' final state."""
    bodies = build_field(DEFAULT_GEOMETRY)
    rng = np.random.default_rng(seed)
    robots = (bodies.striker, bodies.keeper)
    step = chipmunk.stepper(bodies.space) if use_fast else bodies.space.step
    for _ in range(200):
        for body in robots:
            vx, vy, w = (float(v) for v in rng.uniform(-0.3, 0.3, 3))
            if use_fast:
                h = chipmunk.handle(body)
                chipmunk.set_velocity(h, (vx, vy))
                chipmunk.set_angular_velocity(h, w)
            else:
                body.velocity = (vx, vy)
                body.angular_velocity = w
        step(0.01)
    return [(b.position.x, b.position.y, b.angle) for b in (*robots, bodies.ball)]


def test_fast_calls_and_stepper_move_bodies_exactly_as_the_public_api() -> None:
    # The robots start 1.3 m apart and wander; whatever they hit, both paths must
    # agree to the last bit, since traces are compared bit for bit.
    assert chipmunk.FAST  # the pinned pymunk has its binding where we expect it
    for seed in range(3):
        assert _drive(True, seed) == _drive(False, seed)


def test_getters_read_what_the_properties_read() -> None:
    bodies = build_field(DEFAULT_GEOMETRY)
    b = bodies.striker
    b.velocity = (0.12, -0.05)
    b.angle = 0.7
    h = chipmunk.handle(b)
    assert (chipmunk.get_position(h).x, chipmunk.get_position(h).y) == tuple(b.position)
    assert chipmunk.get_angle(h) == b.angle == 0.7
    assert (chipmunk.get_velocity(h).x, chipmunk.get_velocity(h).y) == (0.12, -0.05)


def test_public_fallbacks_do_the_same_as_the_fast_functions() -> None:
    # The fallbacks are what runs if a pymunk release moves its binding.
    bodies = build_field(DEFAULT_GEOMETRY)
    b = bodies.keeper
    chipmunk._py_set_velocity(b, (0.2, 0.1))
    chipmunk._py_set_angular_velocity(b, -0.4)
    h = chipmunk.handle(b)
    assert (chipmunk.get_velocity(h).x, chipmunk.get_velocity(h).y) == (0.2, 0.1)
    assert b.angular_velocity == -0.4
    assert tuple(chipmunk._py_position(b)) == tuple(b.position)
    assert chipmunk._py_angle(b) == b.angle
    assert tuple(chipmunk._py_velocity(b)) == (0.2, 0.1)


def test_stepper_leaves_pending_work_to_pymunk() -> None:
    # A body added since the last step is checked by pymunk's own step: the
    # stepper must not skip that check (here it fails: a massless dynamic body).
    space = pymunk.Space()
    step = chipmunk.stepper(space)
    step(0.01)  # nothing pending: the fast path
    bad = pymunk.Body(0.0, 0.0)
    space.add(bad, pymunk.Circle(bad, 0.1))
    with pytest.raises(AssertionError, match="mass > 0"):
        step(0.01)


def test_stepper_runs_contact_callbacks() -> None:
    space = pymunk.Space()
    space.collision_slop = 0.001
    hits: list[int] = []
    space.on_collision(1, 2, begin=lambda arb, sp, data: hits.append(1))
    a = pymunk.Body(1.0, 1.0)
    a.position = (0.0, 0.0)
    a.velocity = (1.0, 0.0)
    sa = pymunk.Circle(a, 0.1)
    sa.collision_type = 1
    b = pymunk.Body(1.0, 1.0)
    b.position = (0.5, 0.0)
    sb = pymunk.Circle(b, 0.1)
    sb.collision_type = 2
    space.add(a, sa, b, sb)
    step = chipmunk.stepper(space)
    for _ in range(60):  # 0.3 m of gap at 1 m/s: contact after about 0.3 s
        step(0.01)
    assert hits == [1]
