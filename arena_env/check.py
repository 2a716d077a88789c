"""``python -m arena_env.check``: run the ecosystem's own checkers on the environments.

PettingZoo's ``parallel_api_test`` and ``parallel_seed_test`` on the
ParallelEnv, Gymnasium's ``check_env`` on ``ShapingArena/Striker-v0`` and
``ShapingArena/Keeper-v0``; one line per checker, exit status 1 if one fails.
"""

from __future__ import annotations

import contextlib
import io
import sys
import warnings
from collections.abc import Callable

import gymnasium as gym
from gymnasium.utils.env_checker import check_env

import arena_env


def checks() -> list[tuple[str, Callable[[], None]]]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # pettingzoo.test's own imports
        from pettingzoo.test import parallel_api_test, parallel_seed_test

    def gym_check(env_id: str) -> Callable[[], None]:
        def run() -> None:
            env = gym.make(env_id, render_mode="rgb_array")
            try:
                check_env(env.unwrapped)
            finally:
                env.close()

        return run

    return [
        ("pettingzoo parallel_api_test", lambda: parallel_api_test(arena_env.parallel_env())),
        ("pettingzoo parallel_seed_test", lambda: parallel_seed_test(arena_env.parallel_env)),
        (f"gymnasium check_env {arena_env.STRIKER_ID}", gym_check(arena_env.STRIKER_ID)),
        (f"gymnasium check_env {arena_env.KEEPER_ID}", gym_check(arena_env.KEEPER_ID)),
    ]


def main() -> int:
    failed = 0
    for name, run in checks():
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                with contextlib.redirect_stdout(io.StringIO()):  # the checkers' own prints
                    run()
            except Exception as e:
                failed += 1
                print(f"FAIL {name}: {type(e).__name__}: {e}")
                continue
        if caught:
            failed += 1
            print(f"FAIL {name}: {len(caught)} warnings, the first: {caught[0].message}")
        else:
            print(f"ok   {name}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
