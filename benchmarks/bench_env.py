"""Environment throughput: env steps/s against `arena bench`'s full trial, and AsyncVectorEnv.

1. One ``ShapingArena/Striker-v0`` against HAG, stepped with the feint's recorded
   actions, against the full trial of ``arena bench`` (feint vs HAG through
   ``iter_set``) on the same trials, in the same process, best of ``--repeat``
   runs each. Prints both rates and their ratio (target: at least 0.8).
2. ``gymnasium.vector.AsyncVectorEnv`` of ``Keeper-v0`` against feint, 2 workers
   against 1, the same number of steps per worker (target: at least 1.7x on a
   2-core machine), with one control tick per step and with ``ticks_per_step=10``
   (each step then carries ten ticks of work for the same cost around it): with
   gymnasium's defaults; with ``arena_env.async_vector_env(fast_step=False)``
   (gymnasium's pipes, workers pinned, plain actions, ``copy=False``); with
   ``arena_env.async_vector_env`` (the step through shared memory and semaphores)
   unpinned and pinned; beside two bare processes doing the same env steps without
   pipes (the ideal of this machine at that moment), and the same bare steps taken as
   if each had waited for the slower process's (the ideal of a vector env, whose step
   ends with its slowest env's), in interleaved rounds. Each
   setup's line: the best rate of the rounds, the median of the rounds' ratios, the
   rate from the median step time (what other people's runs on a shared machine
   barely move), then the CPU per step of the main process and of each worker
   (Linux /proc).
Run: .venv/bin/python benchmarks/bench_env.py [--trials N] [--vector-steps S] [--rounds R]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import time
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

import arena_env
from agents.policy import action_vector
from agents.registry import make_agent
from arena_core.rollout import iter_set
from arena_core.trace import Trace
from arena_core.types import Role, TrialConfig

SETUPS = {
    "default": "gymnasium's defaults",
    "pipes": "arena_env.async_vector_env(fast_step=False)",
    "unpinned": "arena_env.async_vector_env(pin_workers=False)",
    "arena": "arena_env.async_vector_env",
}


def full_trials(trials: int, seed: int) -> tuple[float, list[Trace]]:
    """Seconds for ``arena bench``'s full trial loop, and the traces it played."""
    striker, keeper = make_agent("feint"), make_agent("hag")
    t0 = time.perf_counter()
    traces = [p.trace for p in iter_set(striker, keeper, trials, seed, TrialConfig())]
    return time.perf_counter() - t0, traces


def env_steps(actions: list[list[np.ndarray]], seed: int) -> tuple[float, int]:
    """Seconds for Striker-v0 vs HAG to step through every trial's actions, and the steps."""
    env = gym.make(arena_env.STRIKER_ID, opponent="hag")
    env.reset(seed=seed)
    env.step(actions[0][0])  # the checker wrapper's first-step checks, outside the timing
    env.reset(seed=seed)
    step, reset = env.step, env.reset
    n = 0
    t0 = time.perf_counter()
    for i, trial in enumerate(actions):
        if i:
            reset()
        for a in trial:
            step(a)
        n += len(trial)
    return time.perf_counter() - t0, n


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (Linux /proc; 0.0 elsewhere)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _keeper(ticks_per_step: int) -> gym.Env[np.ndarray, np.ndarray]:
    return gym.make(arena_env.KEEPER_ID, opponent="feint", ticks_per_step=ticks_per_step)


def _bare(steps: int, ticks_per_step: int, start: Any, done: Any) -> None:
    """One process stepping its own Keeper-v0 in-process: the vector env's work, no pipes."""
    env = _keeper(ticks_per_step)
    env.reset(seed=0)
    act = np.zeros(4)
    env.step(act)
    each = np.empty(steps)
    clock = time.perf_counter
    start.wait()
    t0 = clock()
    for i in range(steps):
        t = clock()
        _, _, terminated, truncated, _ = env.step(act)
        if terminated or truncated:
            env.reset()
        each[i] = clock() - t
    done.put((clock() - t0, float(np.median(each)), each))


def bare_rate(procs: int, steps: int, ticks_per_step: int) -> Run:
    """Steps per second summed over ``procs`` processes each stepping its own env, no pipes.

    The ideal of ``procs`` workers on this machine at this moment: the same CPU work in
    as many processes, started together, with nothing between them.
    """
    ctx = mp.get_context("fork")
    start, done = ctx.Barrier(procs), ctx.Queue()
    ps = [
        ctx.Process(target=_bare, args=(steps, ticks_per_step, start, done)) for _ in range(procs)
    ]
    for p in ps:
        p.start()
    got = [done.get() for _ in ps]
    for p in ps:
        p.join()
    # A vector env's step ends when its slowest env's does: the step times of the
    # processes, taken pairwise, as if each step had waited for the slower one
    # (with a barrier that costs nothing)
    slowest = np.max(np.stack([each for _, _, each in got]), axis=0)
    return Run(
        procs * steps / max(w for w, _, _ in got),
        sum(1.0 / m for _, m, _ in got),
        0.0,
        0.0,
        procs / float(np.mean(slowest)),
    )


class Run(NamedTuple):
    rate: float  # env steps per second, summed over the processes (all steps over the time)
    median_rate: float  # the same from the median step time (what others' runs did not slow)
    main_us: float  # the main process's CPU per vector step
    worker_us: float  # each worker's CPU per env step (mean over the workers)
    # bare processes: the rate had each step waited for the slowest process's step
    lockstep_rate: float = 0.0


def vector_rate(workers: int, steps: int, ticks_per_step: int, setup: str) -> Run:
    """Steps per second summed over ``workers`` Keeper-v0 envs in an AsyncVectorEnv."""
    fns = [lambda: _keeper(ticks_per_step)] * workers
    if setup == "default":
        envs = gym.vector.AsyncVectorEnv(fns)
    else:
        envs = arena_env.async_vector_env(
            arena_env.KEEPER_ID,
            workers,
            fast_step=setup != "pipes",
            pin_workers=setup != "unpinned",
            opponent="feint",
            ticks_per_step=ticks_per_step,
        )
    envs.reset(seed=0)
    act = np.zeros((workers, 4))
    envs.step(act)
    pids = [p.pid or 0 for p in envs.processes]
    each = np.empty(steps)
    clock = time.perf_counter
    w0, c0 = [_cpu_s(p) for p in pids], time.process_time()
    t0 = clock()
    for i in range(steps):
        t = clock()
        envs.step(act)  # autoreset: a finished trial starts the next one
        each[i] = clock() - t
    dt = clock() - t0
    main = time.process_time() - c0
    worker = sum(_cpu_s(p) - w for p, w in zip(pids, w0, strict=True)) / workers
    envs.close()
    median = workers / float(np.median(each))
    return Run(workers * steps / dt, median, 1e6 * main / steps, 1e6 * worker / steps)


def scaling(ticks_per_step: int, steps: int, rounds: int) -> None:
    """2 workers against 1, in interleaved rounds: bare processes, and the vector setups."""
    bare: dict[int, list[Run]] = {1: [], 2: []}
    vec: dict[tuple[str, int], list[Run]] = {}
    for _ in range(rounds):  # interleaved, so every figure sees the same machine
        for n in (1, 2):
            bare[n].append(bare_rate(n, steps * 4, ticks_per_step))
        for setup in SETUPS:
            for n in (1, 2):
                vec.setdefault((setup, n), []).append(vector_rate(n, steps, ticks_per_step, setup))
    k = ticks_per_step

    def figures(one: list[Run], two: list[Run], target: str = "") -> str:
        best1, best2 = max(r.rate for r in one), max(r.rate for r in two)
        each = statistics.median(b.rate / a.rate for a, b in zip(one, two, strict=True))
        med1 = statistics.median(r.median_rate for r in one)
        med2 = statistics.median(r.median_rate for r in two)
        return (
            f"1: {best1:6.0f} ({best1 * k:.0f} ticks/s), 2: {best2:6.0f}; "
            f"ratio {best2 / best1:.2f} ({target}median of the rounds' {each:.2f}); "
            f"median step: 1 {med1:.0f}, 2 {med2:.0f}, ratio {med2 / med1:.2f}"
        )

    print(
        f"ticks_per_step={k}: steps/s summed over the processes, best of {rounds} "
        "interleaved rounds; ratio: best 2 against best 1"
    )
    print(f"  bare processes, no pipes (the ideal): {figures(bare[1], bare[2])}")
    sync1 = max(r.lockstep_rate for r in bare[1])
    sync2 = max(r.lockstep_rate for r in bare[2])
    each_sync = statistics.median(
        b.lockstep_rate / a.lockstep_rate for a, b in zip(bare[1], bare[2], strict=True)
    )
    print(
        "  the same steps, each waiting for the slower process's (a synchronous vector "
        f"env's ideal): 1: {sync1:6.0f}, 2: {sync2:6.0f}; ratio {sync2 / sync1:.2f} "
        f"(median of the rounds' {each_sync:.2f})"
    )
    for setup in SETUPS:
        one, two = vec[(setup, 1)], vec[(setup, 2)]
        print(f"  AsyncVectorEnv, {SETUPS[setup]}: {figures(one, two, 'target 1.7; ')}")
        print(
            "    CPU per vector step: main "
            f"{statistics.median(r.main_us for r in one):.0f} us (1 worker), "
            f"{statistics.median(r.main_us for r in two):.0f} us (2); each worker "
            f"{statistics.median(r.worker_us for r in one):.0f} us (1), "
            f"{statistics.median(r.worker_us for r in two):.0f} us (2)"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=30, help="trials of feint vs HAG (default 30)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="runs of each; best figures")
    ap.add_argument(
        "--vector-steps", type=int, default=4000, help="steps per worker and run (default 4000)"
    )
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds of the vector runs")
    args = ap.parse_args()
    print(f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}")
    full_s, env_s = float("inf"), float("inf")
    ticks = n = 0
    for _ in range(args.repeat):  # interleaved, so both see the same machine
        s, traces = full_trials(args.trials, args.seed)
        full_s = min(full_s, s)
        ticks = sum(t.ticks for t in traces)
        acts = [[action_vector(a, Role.STRIKER) for a in t.actions("striker")] for t in traces]
        s, n = env_steps(acts, args.seed)
        env_s = min(env_s, s)
    assert n == ticks, (n, ticks)
    full_rate, env_rate = ticks / full_s, n / env_s
    print(f"full trial (arena bench: feint vs hag): {full_rate:9.0f} ticks/s  ({ticks} ticks)")
    print(f"Striker-v0 vs hag, feint's actions:     {env_rate:9.0f} steps/s")
    print(f"ratio env / full trial: {env_rate / full_rate:.2f} (target 0.8)")
    for k in (1, 10):
        scaling(k, max(1, args.vector_steps // k), args.rounds)
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
