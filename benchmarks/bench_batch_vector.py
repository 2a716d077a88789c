"""Env-steps a second: ``gym.make_vec(id, n)`` (the native BatchVectorEnv) beside one
``gym.make`` env, in one run, the same random actions (docs/benchmarks.md).

    python benchmarks/bench_batch_vector.py --envs 64 --steps 200

Prints wall and CPU time (``time.process_time``) figures for both and their ratio; on a
shared machine compare the CPU ratio.
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

import arena_env


def run(env_id: str, n: int, steps: int, kw: dict[str, object]) -> tuple[float, float]:
    """(env-steps a wall second, env-steps a CPU second) of ``n`` envs (n = 0: one gym.make)."""
    rng = np.random.default_rng(0)
    if n == 0:
        env = gym.make(env_id, **kw)
        env.reset(seed=1)
        acts = rng.uniform(-1, 1, (steps, 4))
        w0, c0 = time.perf_counter(), time.process_time()
        for a in acts:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        w, c = time.perf_counter() - w0, time.process_time() - c0
        env.close()
        return steps / w, steps / c
    envs = gym.make_vec(env_id, n, **kw)
    envs.reset(seed=1)
    acts = rng.uniform(-1, 1, (steps, n, 4))
    w0, c0 = time.perf_counter(), time.process_time()
    for a in acts:
        envs.step(a)
    w, c = time.perf_counter() - w0, time.process_time() - c0
    envs.close()
    return steps * n / w, steps * n / c


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--id", default=arena_env.KEEPER_ID)
    p.add_argument("--repeat", type=int, default=2)
    args = p.parse_args()
    kw: dict[str, object] = {}
    for _ in range(args.repeat):
        one = run(args.id, 0, args.steps * 4, kw)
        many = run(args.id, args.envs, args.steps, kw)
        print(f"load {os.getloadavg()[0]:.1f}: {args.id}")
        print(f"  one gym.make env:       {one[0]:8.0f} env-steps/s wall, {one[1]:8.0f} per CPU-s")
        print(
            f"  make_vec({args.envs}) native:  {many[0]:8.0f} env-steps/s wall, "
            f"{many[1]:8.0f} per CPU-s"
        )
        print(f"  ratio: {many[0] / one[0]:.2f}x wall, {many[1] / one[1]:.2f}x CPU (target 5x)")


if __name__ == "__main__":
    main()
