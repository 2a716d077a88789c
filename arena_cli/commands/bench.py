"""``arena bench``: the core's cost, measured in one run on one core.

Prints the cost of bare physics stepping for a trial's length (the same
pymunk world, the same number of substeps, no agents, sensing, referee or
trace), the cost of full trials (physics, sensing, referee, both agents,
trace), their ratio and the real-time factor. Figures, not a test: the
machine may be shared, so compare the ratio within one run.

``--batch N`` also plays the same trials (same seeds, same agents' batched forms,
``agents.batched``) in ``arena_core.batch``'s batch of N slots, checks that every
trace equals the scalar one, and prints the batched cost beside the scalar:
``batched speed-up`` (control ticks a second against the scalar full trial) and
``batched / bare physics`` (its cost a trial-tick against bare pymunk steps).
"""

from __future__ import annotations

import argparse
import time

from arena_cli.commands.common import UsageError, agent_for, non_negative_int, positive_int
from arena_core import chipmunk
from arena_core.batch import SetJob, play_sets, prepare_loop
from arena_core.field import build_field
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.robots import Walk
from arena_core.rollout import iter_set, trial_seed
from arena_core.trace import Trace
from arena_core.trial import PenaltyTrial
from arena_core.types import Role, TrialConfig


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("bench", help="measure the cost of the core (physics vs full trials)")
    p.add_argument("--striker", default="feint")
    p.add_argument("--keeper", default="hag")
    p.add_argument("--trials", type=positive_int, default=100)
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument(
        "--repeat", type=positive_int, default=3, help="runs of the whole bench; best figures"
    )
    p.add_argument(
        "--batch",
        type=positive_int,
        default=None,
        metavar="N",
        help="also play the trials in a batch of N slots (arena_core.batch) and compare",
    )
    p.set_defaults(func=run)


def bare_physics_s(ticks: int, config: TrialConfig) -> float:
    """Seconds to step a fresh field ``ticks`` control ticks with physics only."""
    bodies = build_field(DEFAULT_GEOMETRY)
    h = config.control_dt / config.physics_substeps
    step = chipmunk.stepper(bodies.space)
    n = ticks * config.physics_substeps
    t0 = time.perf_counter()
    for _ in range(n):
        step(h)
    return time.perf_counter() - t0


def walking_physics_s(traces: list[Trace], config: TrialConfig) -> float:
    """Seconds to replay the trials' recorded actions through the walk model and pymunk.

    The physics of a trial as it is played (bodies moving and colliding), without
    sensing, referee, agents or trace.
    """
    lim = config.limits
    dt = config.control_dt
    h = dt / config.physics_substeps
    substeps = range(config.physics_substeps)
    angle = chipmunk.get_angle
    total = 0.0
    for trace in traces:
        bodies = build_field(DEFAULT_GEOMETRY)
        hs, hk = chipmunk.handle(bodies.striker), chipmunk.handle(bodies.keeper)
        ws, wk = Walk(hs, lim, dt), Walk(hk, lim, dt)
        step = chipmunk.stepper(bodies.space)
        actions = list(zip(trace.actions("striker"), trace.actions("keeper"), strict=True))
        t0 = time.perf_counter()
        for sa, ka in actions:
            ws.drive(angle(hs), sa)
            wk.drive(angle(hk), ka)
            for _ in substeps:
                step(h)
        total += time.perf_counter() - t0
    return total


def core_replay_s(traces: list[Trace], config: TrialConfig, set_seed: int) -> float:
    """Seconds to replay the trials' recorded actions through ``PenaltyTrial.step``.

    Everything of a full trial but the agents: physics, sensing, referee, trace.
    The replayed trials are the same trials (same seeds, same actions), so their
    outcomes must match; a mismatch is a determinism bug and stops the bench.
    """
    total = 0.0
    for i, trace in enumerate(traces):
        actions = list(zip(trace.actions("striker"), trace.actions("keeper"), strict=True))
        t0 = time.perf_counter()
        trial = PenaltyTrial(config, trial_seed(set_seed, i), i)
        step = trial.step
        for sa, ka in actions:
            step(sa, ka)
        total += time.perf_counter() - t0
        if trial.trace.flat != trace.flat:
            raise RuntimeError(f"trial {i} replayed differently: the core is not deterministic")
    return total


def batched_s(
    striker: str, keeper: str, traces: list[Trace], trials: int, seed: int, slots: int
) -> tuple[float, float]:
    """Seconds to play the set in a batch of ``slots``, and the mean number of slots busy.

    The batched set must give the scalar set's traces; a difference stops the bench.
    """
    from agents.batched import batched

    s, k = batched(agent_for(striker, Role.STRIKER)), batched(agent_for(keeper, Role.KEEPER))
    if s is None or k is None:
        which = striker if s is None else keeper
        raise UsageError(f"--batch: {which!r} has no batched form (agents.batched)")
    prepare_loop()  # the compiled loop is built or loaded before the clock starts
    t0 = time.perf_counter()
    played = play_sets([SetJob(s, k, trials, seed)], slots)[0]
    elapsed = time.perf_counter() - t0
    for i, (p, trace) in enumerate(zip(played, traces, strict=True)):
        assert p.trace is not None
        if p.trace.flat != trace.flat or p.trace.events != trace.events:
            raise RuntimeError(f"trial {i} played differently in the batch")
    ticks = sum(t.ticks for t in traces)
    longest = max(t.ticks for t in traces)
    # steps of the batch: at least the longest trial; busy slots a step on average
    return elapsed, ticks / max(longest, -(-ticks // slots))


def run(args: argparse.Namespace) -> int:
    config = TrialConfig()
    if args.batch is not None:
        from agents.batched import batched

        for spec, role in ((args.striker, Role.STRIKER), (args.keeper, Role.KEEPER)):
            if batched(agent_for(spec, role)) is None:
                raise UsageError(f"--batch: {spec!r} has no batched form (agents.batched)")
    best: dict[str, float] = {}
    ticks = 0
    sim_s = 0.0
    for _ in range(args.repeat):
        # Every figure is the best of the repeats: on a shared machine the least
        # disturbed run is the closest to the code's own cost.
        striker = agent_for(args.striker, Role.STRIKER)
        keeper = agent_for(args.keeper, Role.KEEPER)
        ticks = 0
        sim_s = 0.0
        traces = []
        t0 = time.perf_counter()
        for played in iter_set(striker, keeper, args.trials, args.seed, config):
            ticks += played.trace.ticks
            sim_s += played.result.duration_s
            traces.append(played.trace)
        run_s = {
            "full": time.perf_counter() - t0,
            "core": core_replay_s(traces, config, args.seed),
            "bare": bare_physics_s(ticks, config),
            "walking": walking_physics_s(traces, config),
        }
        if args.batch is not None:
            run_s["batched"], busy = batched_s(
                args.striker, args.keeper, traces, args.trials, args.seed, args.batch
            )
        for k, v in run_s.items():
            best[k] = min(best.get(k, v), v)
    full, core, bare, walking = best["full"], best["core"], best["bare"], best["walking"]
    per_trial = full / args.trials

    def us(x: float) -> str:
        return f"{x / ticks * 1e6:7.2f} us per tick"

    print(
        f"{args.striker} vs {args.keeper}: {args.trials} trials, {ticks} control ticks, "
        f"{sim_s:.1f} s simulated, {config.physics_substeps} physics substeps per tick; "
        f"best of {args.repeat}"
    )
    print(f"bare physics:    {us(bare)}  (pymunk steps only)")
    print(
        f"walking physics: {us(walking)}  (the recorded actions through the walk model and pymunk)"
    )
    print(f"core, no agents: {us(core)}  (the recorded actions through PenaltyTrial: physics,")
    print("                                     sensing, referee, trace)")
    print(
        f"full trial:      {us(full)}  ({per_trial * 1e3:.2f} ms per trial; agents "
        f"{(full - core) / ticks * 1e6:.2f} us per tick)"
    )
    print(
        f"ratio full / bare physics: {full / bare:.1f}; full / walking physics: "
        f"{full / walking:.1f} (target 3)"
    )
    print(f"real-time factor: {sim_s / full:.0f}x (target 1000x)")
    if args.batch is not None:
        batch = best["batched"]
        print(
            f"batched, {args.batch} slots: {us(batch)}  (the same trials, traces equal; "
            f"about {busy:.0f} slots busy a step)"
        )
        print(f"batched speed-up: {full / batch:.2f}x (target 5x)")
        print(f"batched / bare physics: {batch / bare:.1f} (target 6.0)")
    return 0
