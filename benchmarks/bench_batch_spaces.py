"""Physics of N fields: one pymunk space per field, or all N fields in one space.

The arrangement question of arena_core.batch (docs/game.md, "Batched trials"). Both
step the same scene: N copies of the trial's field, the robots walking (each its own
velocity, changed every half second) and the ball rolling. In one space the fields lie
side by side, 20 m apart, so that no shape of one meets a shape of another. Prints the
CPU time per field-step of each arrangement, and whether a field away from the origin
keeps the positions of the field at the origin (the exactness question): it does not,
since x + 20 k rounds otherwise than x.

    .venv/bin/python benchmarks/bench_batch_spaces.py --fields 64

``--loop`` measures instead the batch's loop over its spaces (issue 24): a
``TrialBatch`` of N slots whose robots walk (each its own command, changed every half
second, no kick), the CPU time a trial-tick of that loop (velocities in, the substeps,
the ball's friction, the state out) with the compiled loop and with the Python one
(``ARENA_BATCH_LOOP``), and the floor: the same spaces stepped by ``cpSpaceStep`` alone.
"""

from __future__ import annotations

import argparse
import os
import time

import pymunk

from arena_core import chipmunk
from arena_core.field import build_field
from arena_core.geometry import DEFAULT_GEOMETRY

SPACING = 20.0  # m between fields in one space: more than a field and its surround


def _copy_into(space: pymunk.Space, dx: float) -> list[pymunk.Body]:
    """A copy of a fresh field's shapes and bodies in ``space``, moved ``dx`` along x."""
    src = build_field(DEFAULT_GEOMETRY)
    moved: dict[pymunk.Body, pymunk.Body] = {}
    for body in (src.striker, src.keeper, src.ball):
        b = pymunk.Body(body.mass, body.moment)
        b.position = (body.position.x + dx, body.position.y)
        b.angle = body.angle
        moved[body] = b
        space.add(b)
    for shape in src.space.shapes:
        body = moved.get(shape.body, space.static_body)
        if isinstance(shape, pymunk.Circle):
            off = shape.offset
            ox = off.x + (dx if shape.body is src.space.static_body else 0.0)
            new: pymunk.Shape = pymunk.Circle(body, shape.radius, (ox, off.y))
        else:
            assert isinstance(shape, pymunk.Segment)
            a, b = shape.a, shape.b
            new = pymunk.Segment(body, (a.x + dx, a.y), (b.x + dx, b.y), shape.radius)
        new.elasticity, new.friction, new.filter = shape.elasticity, shape.friction, shape.filter
        space.add(new)
    return [moved[src.striker], moved[src.keeper], moved[src.ball]]


def _drive(bodies: list[pymunk.Body], k: int, i: int) -> None:
    s = 0.2 if (i // 50 + k) % 2 else -0.2
    bodies[0].velocity = (0.2, s)
    bodies[1].velocity = (0.0, -s)
    if i % 200 == 0:
        bodies[2].velocity = (1.5, 0.3 * s)


def run(fields: int, ticks: int) -> None:
    h = 0.01
    separate = [build_field(DEFAULT_GEOMETRY) for _ in range(fields)]
    groups = [[f.striker, f.keeper, f.ball] for f in separate]
    steps = [chipmunk.stepper(f.space) for f in separate]
    t0 = time.process_time()
    for i in range(ticks):
        for k, (g, step) in enumerate(zip(groups, steps, strict=True)):
            _drive(g, k, i)
            step(h)
            step(h)
    sep = (time.process_time() - t0) / (ticks * fields)
    one = pymunk.Space()
    one.iterations, one.collision_slop = 10, 0.001
    joined = [_copy_into(one, k * SPACING) for k in range(fields)]
    step_one = chipmunk.stepper(one)
    t0 = time.process_time()
    for i in range(ticks):
        for k, g in enumerate(joined):
            _drive(g, k, i)
        step_one(h)
        step_one(h)
    together = (time.process_time() - t0) / (ticks * fields)
    # exactness: field 0 of the joined space against field 2 (40 m along), driven alike
    base = joined[0][0].position.x
    far = joined[2][0].position.x - 2 * SPACING
    print(f"{fields} fields, {ticks} ticks of 2 substeps, CPU time a field-tick:")
    print(f"  one space per field: {sep * 1e6:6.2f} us (driving the bodies included)")
    print(f"  all in one space:    {together * 1e6:6.2f} us")
    print(f"  a field 40 m along keeps the origin's positions: {base == far} ({base!r}, {far!r})")


def run_loop(fields: int, ticks: int) -> None:
    import numpy as np

    from arena_core.batch import batch_loop, batch_trial

    spent = [0.0]

    def timed(f):  # type: ignore[no-untyped-def]
        def g(*a, **k):  # type: ignore[no-untyped-def]
            t = time.process_time()
            r = f(*a, **k)
            spent[0] += time.process_time() - t
            return r

        return g

    t, c = time.perf_counter(), time.process_time()
    built = batch_loop.prepare_loop()
    print(
        f"{built} loop built or loaded: {time.process_time() - c:.2f} s CPU, "
        f"{time.perf_counter() - t:.2f} s wall (numba's import included)"
    )
    batch_loop.physics_compiled = timed(batch_loop.physics_compiled)
    batch_trial.physics_memory = timed(batch_trial.physics_memory)
    print(f"{fields} slots, {ticks} ticks of walking robots, CPU time a trial-tick:")
    for mode in ("python", "numba", "python", "numba"):
        os.environ[batch_loop.ENV] = mode
        tb = batch_trial.TrialBatch(fields)
        for slot in range(fields):
            tb.start(slot, slot)
        rng = np.random.default_rng(0)
        sa, ka = np.zeros((fields, 5)), np.zeros((fields, 5))
        spent[0] = 0.0
        for i in range(ticks):
            if i % 25 == 0:
                sa[:, :3] = rng.uniform(-0.6, 0.6, (fields, 3))
                ka[:, :3] = rng.uniform(-0.6, 0.6, (fields, 3))
            tb.observations()
            tb.step(sa, ka)
        loop = spent[0] / (ticks * fields)
        step_c = chipmunk._lib.cpSpaceStep
        ptrs = [s.bodies.space._space for s in tb.slots if s is not None]
        h = tb._h
        t = time.process_time()
        for _ in range(ticks):
            for ptr in ptrs:
                step_c(ptr, h)
                step_c(ptr, h)
        floor = (time.process_time() - t) / (ticks * fields)
        kind = "compiled" if tb.compiled else "Python"
        print(f"  {kind:8} loop: {loop * 1e6:6.2f} us; cpSpaceStep alone {floor * 1e6:6.2f} us")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fields", type=int, default=64)
    p.add_argument("--ticks", type=int, default=300)
    p.add_argument("--loop", action="store_true", help="the batch's loop over its spaces")
    args = p.parse_args()
    if args.loop:
        run_loop(args.fields, args.ticks)
    else:
        run(args.fields, args.ticks)


if __name__ == "__main__":
    main()
