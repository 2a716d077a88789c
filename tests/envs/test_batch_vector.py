"""BatchVectorEnv (gym.make_vec's native vector env) steps as SyncVectorEnv over gym.make envs."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv

import arena_env
from arena_core.types import Role
from arena_env.batch_vector import BatchVectorEnv

from .test_vector_fast import assert_same


def _actions(rng: np.random.Generator, n: int) -> np.ndarray:
    """Walks of every size, and now and then a command (a kick or a dive)."""
    a = rng.uniform(-1.2, 1.2, (n, 4))
    a[:, 3] = np.where(rng.random(n) < 0.05, rng.choice([-1.0, 1.0], n), 0.0)
    return a


def _side_by_side(
    env_id: str, n: int, steps: int, mode: AutoresetMode, **kw: Any
) -> dict[str, int]:
    native = gym.make_vec(env_id, n, autoreset_mode=mode, **kw)
    sync = SyncVectorEnv([lambda: gym.make(env_id, **kw)] * n, autoreset_mode=mode)
    assert isinstance(native, BatchVectorEnv)
    seen = {"ended": 0, "nonzero": 0}
    rng = np.random.default_rng(5)
    try:
        assert_same(native.reset(seed=9), sync.reset(seed=9), "reset", ordered=False)
        for k in range(steps):
            a = _actions(rng, n)
            got, want = native.step(a), sync.step(a)
            assert_same(got, want, f"step {k}", ordered=False)
            done = want[2] | want[3]
            seen["ended"] += int(done.sum())
            seen["nonzero"] += int((want[1] != 0.0).sum())
            if mode is AutoresetMode.DISABLED and done.any():
                opts = {"reset_mask": done}
                assert_same(
                    native.reset(options=opts), sync.reset(options=opts), f"mask {k}", False
                )
            if k == 3 * steps // 4:  # a seeded reset of all, mid-trial
                assert_same(native.reset(seed=k), sync.reset(seed=k), f"reset {k}", False)
    finally:
        native.close()
        sync.close()
    return seen


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_keeper_envs_step_as_the_sync_vector_env(mode: AutoresetMode) -> None:
    """Against feint (batched), 4 envs, short trials: goals, saves and timeouts end
    episodes at different steps; every observation, reward, flag and info is equal."""
    seen = _side_by_side(arena_env.KEEPER_ID, 4, 800, mode, opponent="feint", time_limit_s=6.0)
    assert seen["ended"] >= 4 and seen["nonzero"] >= 2  # outcomes, not only timeouts


def test_striker_envs_with_shaping_and_held_actions() -> None:
    """Striker against HAG, 3 envs, 3 ticks a step, shaped rewards, a TimeLimit of 40 steps."""
    seen = _side_by_side(
        arena_env.STRIKER_ID,
        3,
        150,
        AutoresetMode.SAME_STEP,
        time_limit_s=4.0,
        shaping=0.5,
        ticks_per_step=3,
        max_episode_steps=40,
    )
    assert seen["ended"] >= 6


def test_an_opponent_without_a_batched_form_plays_env_by_env() -> None:
    seen = _side_by_side(
        arena_env.KEEPER_ID, 3, 250, AutoresetMode.NEXT_STEP, opponent="random", time_limit_s=2.0
    )
    assert seen["ended"] >= 3


def test_make_vec_modes() -> None:
    native = gym.make_vec(arena_env.KEEPER_ID, 2)
    assert isinstance(native, BatchVectorEnv)
    assert native.spec is not None and native.spec.id == arena_env.KEEPER_ID
    assert native.max_episode_steps == arena_env.MAX_EPISODE_STEPS
    assert native.observation_space.shape == (2, 13)
    assert native.metadata["render_fps"] == 50
    native.close()
    sync = gym.make_vec(arena_env.KEEPER_ID, 2, vectorization_mode="sync")
    assert type(sync) is SyncVectorEnv  # gymnasium's own, asked for by name
    sync.close()
    plain = gym.make_vec(arena_env.KEEPER_ID, 2, vectorization_mode="async")
    assert type(plain) is AsyncVectorEnv
    plain.close()


def test_bad_use_is_refused() -> None:
    env = BatchVectorEnv(Role.KEEPER, 2)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros((2, 4)))
    env.reset(seed=1)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="2 envs"):
        env.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="render"):
        BatchVectorEnv(Role.KEEPER, 2, render_mode="rgb_array")
    with pytest.raises(ValueError, match="num_envs"):
        BatchVectorEnv(Role.KEEPER, 0)
