"""Environment throughput: env steps/s against `arena bench`'s full trial, and AsyncVectorEnv.

1. One ``ShapingArena/Striker-v0`` against HAG, stepped with the feint's recorded
   actions, against the full trial of ``arena bench`` (feint vs HAG through
   ``iter_set``) on the same trials, in the same process, best of ``--repeat``
   runs each. Prints both rates and their ratio (target: at least 0.8).
2. ``gymnasium.vector.AsyncVectorEnv`` of ``Keeper-v0`` against feint, 2 workers
   against 1, the same number of steps per worker (target: at least 1.7x on a
   2-core machine), with one control tick per step and with ``ticks_per_step=10``
   (each step then carries ten ticks of work for the same cost of the pipes).
Run: .venv/bin/python benchmarks/bench_env.py [--trials N] [--vector-steps S]
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

import arena_env
from agents.policy import action_vector
from agents.registry import make_agent
from arena_core.rollout import iter_set
from arena_core.trace import Trace
from arena_core.types import Role, TrialConfig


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


def vector_rate(workers: int, steps: int, ticks_per_step: int = 1) -> float:
    """Steps per second summed over ``workers`` Keeper-v0 envs in an AsyncVectorEnv."""
    envs = gym.vector.AsyncVectorEnv(
        [
            lambda: gym.make(arena_env.KEEPER_ID, opponent="feint", ticks_per_step=ticks_per_step)
            for _ in range(workers)
        ]
    )
    envs.reset(seed=0)
    act = np.zeros((workers, 4))
    envs.step(act)
    t0 = time.perf_counter()
    for _ in range(steps):
        envs.step(act)  # autoreset: a finished trial starts the next one
    dt = time.perf_counter() - t0
    envs.close()
    return workers * steps / dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=30, help="trials of feint vs HAG (default 30)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="runs of each; best figures")
    ap.add_argument("--vector-steps", type=int, default=20000, help="steps per worker")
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
        n_steps = max(1, args.vector_steps // k)
        one = max(vector_rate(1, n_steps, k) for _ in range(args.repeat))
        two = max(vector_rate(2, n_steps, k) for _ in range(args.repeat))
        print(
            f"AsyncVectorEnv Keeper-v0 vs feint, ticks_per_step={k}: "
            f"1 worker {one:.0f} steps/s ({one * k:.0f} ticks/s), 2 workers {two:.0f} steps/s; "
            f"ratio {two / one:.2f} (target 1.7)"
        )


if __name__ == "__main__":
    main()
