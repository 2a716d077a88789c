"""The researchers' conventions (issue 24 item 4): registered episode bound and kwargs,
PettingZoo's ``max_cycles`` and ``state()``, checked with the libraries' own test functions."""

from __future__ import annotations

import dataclasses
import math
import os
import warnings

import gymnasium as gym
import numpy as np
import pytest

import arena_env
import arena_env.parallel as penalty_parallel
from arena_core.types import Outcome, TrialConfig
from arena_env.episode import max_episode_steps
from arena_env.parallel import STATE_FIELDS, PenaltyParallelEnv

with warnings.catch_warnings():
    # pettingzoo.test imports its classic envs through a deprecated path (a warning on import)
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import max_cycles_test, parallel_api_test, state_test

STILL = np.zeros(4)


def test_the_registered_bound_and_kwargs() -> None:
    # by hand: 60 s to kick, 0.6 s of wind-up, 8 s of rolling, at 0.02 s a tick, + 2 ticks
    assert max_episode_steps(TrialConfig()) == 3430 + 2
    assert max_episode_steps(TrialConfig(), 5) == 687  # 3432 / 5 = 686.4, rounded up
    cfg = dataclasses.replace(TrialConfig(), time_limit_s=2.0, settle_limit_s=1.0)
    assert max_episode_steps(cfg, 3) == math.ceil((180 + 2) / 3)
    for env_id, opponent in ((arena_env.KEEPER_ID, "feint"), (arena_env.STRIKER_ID, "hag")):
        spec = gym.spec(env_id)
        assert spec.max_episode_steps == 3432
        assert spec.kwargs == {"opponent": opponent}
        env = gym.make(env_id)
        assert env.spec is not None and env.spec.max_episode_steps == 3432
        assert env.unwrapped.opponent_name == opponent  # type: ignore[attr-defined]
        env.close()


def test_a_timeout_is_the_trials_own_truncation_before_the_time_limit_wrapper() -> None:
    env = gym.make(arena_env.STRIKER_ID)  # a still striker never kicks: timeout at 60 s
    env.reset(seed=3)
    steps, truncated, info = 0, False, {}
    while not truncated:
        _, _, terminated, truncated, info = env.step(STILL)
        steps += 1
        assert not terminated
    assert steps == 3000 < 3432
    assert info["outcome"] == Outcome.TIMEOUT.value  # the trial's, not the wrapper's
    env.close()


def test_an_outcome_ends_the_episode_inside_the_bound() -> None:
    env = gym.make(arena_env.KEEPER_ID)  # feint against a still keeper scores or misses
    env.reset(seed=1)
    steps, done, info = 0, False, {}
    while not done:
        _, _, terminated, truncated, info = env.step(STILL)
        steps += 1
        done = terminated or truncated
    assert terminated and "outcome" in info and steps < 3432
    env.close()


def test_max_cycles_test() -> None:
    max_cycles_test(penalty_parallel)


def test_max_cycles_truncates_every_agent() -> None:
    par = PenaltyParallelEnv(max_cycles=7)
    par.reset(seed=0)
    for _ in range(6):
        _, _, term, trunc, _ = par.step({"striker": STILL, "keeper": STILL})
        assert not any(term.values()) and not any(trunc.values())
    _, _, term, trunc, _ = par.step({"striker": STILL, "keeper": STILL})
    assert trunc == {"striker": True, "keeper": True} and not any(term.values())
    assert par.agents == [] and par.trial.referee.outcome is None
    par.reset()  # the counter starts again with the next trial
    par.step({"striker": STILL, "keeper": STILL})
    assert par.agents == ["striker", "keeper"]
    assert PenaltyParallelEnv(ticks_per_step=5).max_cycles == 687
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="max_cycles"):
            PenaltyParallelEnv(max_cycles=bad)  # type: ignore[arg-type]


def test_pettingzoo_state_test_and_parallel_api_test_with_state() -> None:
    state_test(penalty_parallel.env(), penalty_parallel.parallel_env(), num_cycles=50)
    parallel_api_test(PenaltyParallelEnv(time_limit_s=2.0), num_cycles=200)


def test_the_state_is_the_true_world_in_the_field_frame() -> None:
    par = PenaltyParallelEnv()  # noisy, delayed sensing: the state is the truth all the same
    with pytest.raises(RuntimeError, match="reset"):
        par.state()
    par.reset(seed=4)
    dive_left = np.array([0.0, 0.0, 0.0, 1.0])
    for _ in range(30):
        par.step({"striker": np.array([0.5, 0.0, 0.1, 0.0]), "keeper": dive_left})
    s = par.state()
    w = par.trial.state()
    assert s.shape == (13,) and len(STATE_FIELDS) == 13 and s.dtype == np.float64
    assert s.tolist() == [*w.striker, *w.keeper, *w.ball, *w.ball_velocity, 0.0, 1.0, w.t]
    assert s[11] == 1.0  # the keeper dived to its left at the first tick
    assert s[12] == pytest.approx(30 * 0.02)  # 30 ticks
    assert par.state_space.contains(s)
    # the keeper's observation of the striker is noisy; the state is not
    obs = par._observe()["keeper"]
    assert obs[3:5].tolist() != s[0:2].tolist()


def test_vector_workers_are_left_to_the_scheduler_by_default() -> None:
    cpus = os.sched_getaffinity(0)
    envs = arena_env.async_vector_env(arena_env.KEEPER_ID, 2, time_limit_s=1.0)
    try:
        assert [os.sched_getaffinity(p.pid or 0) for p in envs.processes] == [cpus, cpus]
        envs.reset(seed=0)
        envs.step(np.zeros((2, 4)))
    finally:
        envs.close()
