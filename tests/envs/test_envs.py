"""The environments: the ecosystem's own checkers, the core's trace, vector envs, render."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import warnings
from typing import Any

import gymnasium as gym
import httpx
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import arena_env
from agents.policy import action_from_vector, action_vector, observation_vector
from agents.registry import make_agent
from arena_core.rollout import iter_set
from arena_core.types import Action, Outcome, Role
from arena_env.fast_step import FastStepAsyncVectorEnv
from arena_env.parallel import PenaltyParallelEnv
from tests.loopback import REPO
from tournament.sets import config_for

with warnings.catch_warnings():
    # pettingzoo.test imports its classic envs through a deprecated path (a warning on import)
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import parallel_api_test, parallel_seed_test


def test_parallel_api_test() -> None:
    parallel_api_test(PenaltyParallelEnv(), num_cycles=1000)


def test_parallel_api_test_to_the_end_of_a_trial() -> None:
    # A 2 s limit: the random actions never score, so every rollout ends in a truncation.
    parallel_api_test(PenaltyParallelEnv(time_limit_s=2.0), num_cycles=200)


def test_parallel_seed_test() -> None:
    parallel_seed_test(lambda: PenaltyParallelEnv(), num_cycles=300)


@pytest.mark.parametrize("env_id", [arena_env.STRIKER_ID, arena_env.KEEPER_ID])
def test_gymnasium_check_env(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


def test_an_episode_replays_arena_play() -> None:
    """Episode i after reset(seed=S) is trial i of ``arena play --seed S``: same trace."""
    seed, trials = 5, 3
    out = subprocess.run(
        [sys.executable, "-m", "arena_cli.main", "play", "--striker", "feint", "--keeper", "hag",
         "--trials", str(trials), "--seed", str(seed), "--json", "-"],
        cwd=REPO, capture_output=True, text=True, check=True,
    )  # fmt: skip
    cli = json.loads(out.stdout)["trials"]
    played = list(iter_set(make_agent("feint"), make_agent("hag"), trials, seed))  # arena play's
    single = gym.make(arena_env.STRIKER_ID, opponent="hag")
    parallel = PenaltyParallelEnv()
    outcomes = set()
    for i, p in enumerate(played):
        single.reset(seed=seed if i == 0 else None)
        parallel.reset(seed=seed if i == 0 else None)
        sa, ka = p.trace.actions("striker"), p.trace.actions("keeper")
        reward = 0.0
        for k, (a, b) in enumerate(zip(sa, ka, strict=True)):
            _, reward_k, terminated, truncated, _ = single.step(action_vector(a, Role.STRIKER))
            r = float(reward_k)
            _, rewards, _, _, _ = parallel.step(
                {"striker": action_vector(a, Role.STRIKER), "keeper": action_vector(b, Role.KEEPER)}
            )
            assert (terminated or truncated) == (k == len(sa) - 1)
            assert rewards == {"striker": r, "keeper": -r}
            reward += r
        for env_trial in (single.unwrapped.trial, parallel.trial):  # type: ignore[attr-defined]
            assert env_trial.trace.flat == p.trace.flat
            assert env_trial.trace.events == p.trace.events
            assert env_trial.result() == p.result
        assert p.result.outcome.value == cli[i]["outcome"]
        assert round(p.result.duration_s, 6) == cli[i]["duration_s"]
        assert reward == (1.0 if p.result.outcome is Outcome.GOAL else -1.0)
        outcomes.add(p.result.outcome)
    assert Outcome.GOAL in outcomes and Outcome.SAVED in outcomes  # both rewards were checked


def test_the_observation_is_the_seats_observation() -> None:
    env = PenaltyParallelEnv()
    obs, _ = env.reset(seed=3)
    so, ko = env.trial.observations()
    assert np.array_equal(obs["striker"], observation_vector(so))
    assert np.array_equal(obs["keeper"], observation_vector(ko))
    true = env.trial.state()
    assert obs["striker"][0] != true.striker.x  # the sensing's localisation error

    exact = PenaltyParallelEnv(full_visibility=True)
    obs, _ = exact.reset(seed=3)
    s = exact.trial.state()
    assert obs["striker"][:6].tolist() == [*s.striker, *s.keeper]
    assert obs["keeper"][:8].tolist() == [*s.keeper, *s.striker, *s.ball]


def test_action_encoding() -> None:
    assert action_from_vector([0.5, -0.2, 0.1, 0.9], Role.STRIKER) == Action(0.5, -0.2, 0.1, True)
    assert action_from_vector([0, 0, 0, 0.4], Role.STRIKER) == Action(0.0, 0.0, 0.0, False)
    assert action_from_vector([0, 0, 0, 0.9], Role.KEEPER).dive == 1  # its left
    assert action_from_vector([0, 0, 0, -0.9], Role.KEEPER).dive == -1
    assert action_from_vector([0, 0, 0, 0.3], Role.KEEPER).dive == 0
    for a in (Action(0.25, -1.0, 0.5, True), Action(0.1, 0.2, 0.3, False, -1)):
        role = Role.STRIKER if a.kick else Role.KEEPER
        assert action_from_vector(action_vector(a, role), role) == a
    with pytest.raises(ValueError, match="4 numbers"):
        action_from_vector([0.0, 1.0], Role.KEEPER)
    with pytest.raises(ValueError, match="no action for keeper"):
        env = PenaltyParallelEnv()
        env.reset(seed=0)
        env.step({"striker": np.zeros(4)})


def test_shaping_adds_d_star_per_tick() -> None:
    env = PenaltyParallelEnv(shaping=2.0)
    env.reset(seed=0)
    d = env.trial.last_d_star
    _, rewards, _, _, info = env.step({"striker": np.zeros(4), "keeper": np.zeros(4)})
    d_next = info["striker"]["d_star"]
    assert d is not None and d_next is not None
    assert rewards["striker"] == pytest.approx(2.0 * d_next * 0.02)
    assert rewards["keeper"] == -rewards["striker"]


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs_step(mode: str) -> None:
    envs = gym.make_vec(
        arena_env.KEEPER_ID,
        num_envs=2,
        vectorization_mode=mode,
        opponent="feint",
        time_limit_s=1.0,
    )
    obs, _ = envs.reset(seed=7)
    assert obs.shape == (2, 13)
    truncations = 0
    for _ in range(120):  # 50 ticks a trial: at least two trials per env, with autoreset
        obs, rewards, terminated, truncated, _ = envs.step(np.zeros((2, 4)))
        assert obs.shape == (2, 13) and np.isfinite(obs).all()
        assert not terminated.any()  # a feint does not shoot within 1 s
        assert (rewards == 0.0).all()  # a timeout is a truncation without reward
        truncations += int(truncated.sum())
    assert truncations >= 4
    envs.close()


@pytest.mark.parametrize("fast_step", [True, False])  # more in tests/envs/test_vector_fast.py
def test_async_vector_env_steps_as_the_sync_one_with_its_workers_pinned(fast_step: bool) -> None:
    kwargs: dict[str, Any] = {"opponent": "feint", "time_limit_s": 1.0}
    cpus = os.sched_getaffinity(0)
    fast = arena_env.async_vector_env(
        arena_env.KEEPER_ID, 3, fast_step=fast_step, pin_workers=True, **kwargs
    )
    assert isinstance(fast, FastStepAsyncVectorEnv) == fast_step
    sync = gym.make_vec(arena_env.KEEPER_ID, num_envs=3, vectorization_mode="sync", **kwargs)
    try:
        # the workers, each on a core of its own in turn; this process stays where it was
        # (AsyncVectorEnv builds its first env here too, to read the spaces)
        assert os.sched_getaffinity(0) == cpus
        pinned = [os.sched_getaffinity(p.pid or 0) for p in fast.processes]
        assert pinned == [{sorted(cpus)[i % len(cpus)]} for i in range(3)]
        got, _ = fast.reset(seed=3)
        want, _ = sync.reset(seed=3)
        assert np.array_equal(got, want)
        rng = np.random.default_rng(0)
        for _ in range(60):  # past the 1 s time limit: an autoreset in every env
            act = rng.uniform(-1.0, 1.0, (3, 4))
            got_step, want_step = fast.step(act), sync.step(act)
            for a, b in zip(got_step[:4], want_step[:4], strict=True):
                assert np.array_equal(a, b)
            assert got_step[4]["tick"].tolist() == want_step[4]["tick"].tolist()
    finally:
        fast.close()
        sync.close()
    with pytest.raises(ValueError, match="num_envs must be at least 1"):
        arena_env.async_vector_env(arena_env.KEEPER_ID, 0)


def test_rgb_array_top_view() -> None:
    env = gym.make(arena_env.STRIKER_ID, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert isinstance(img, np.ndarray) and img.dtype == np.uint8
    view = env.unwrapped._renderer._top  # type: ignore[attr-defined]
    s = env.unwrapped.trial.state()  # type: ignore[attr-defined]
    assert img.shape == (view.h, view.w, 3)
    for pose, rgb in ((s.striker, (38, 110, 224)), (s.keeper, (226, 74, 42))):
        # a point of the body behind its centre (the heading tick is drawn in front)
        x = pose.x - 0.07 * math.cos(pose.theta)
        y = pose.y - 0.07 * math.sin(pose.theta)
        col, row = view._px(x, y)
        assert tuple(img[int(row), int(col)]) == rgb
    col, row = view._px(-2.0, 1.5)
    assert tuple(img[int(row), int(col)]) == (34, 104, 48)  # grass


def test_a_bad_render_mode_is_refused() -> None:
    with pytest.raises(ValueError, match="render_mode"):
        PenaltyParallelEnv(render_mode="ascii")


def test_ticks_per_step_holds_the_action() -> None:
    fine, coarse = (
        PenaltyParallelEnv(time_limit_s=1.0),
        PenaltyParallelEnv(time_limit_s=1.0, ticks_per_step=5),
    )
    fine.reset(seed=2)
    coarse.reset(seed=2)
    act = {"striker": np.array([1.0, 0.3, 0.0, 0.0]), "keeper": np.array([0.0, 1.0, 0.2, 0.0])}
    steps = 0
    while coarse.agents:
        _, _, _, truncated, _ = coarse.step(act)
        steps += 1
        for _ in range(5):
            fine.step(act)
    assert steps == 10 and truncated == {"striker": True, "keeper": True}  # 50 ticks, 1 s
    assert coarse.trial.trace.flat == fine.trial.trace.flat
    check_env(gym.make(arena_env.KEEPER_ID, ticks_per_step=10).unwrapped)
    with pytest.raises(ValueError, match="ticks_per_step"):
        PenaltyParallelEnv(ticks_per_step=0)


def test_human_render_serves_the_viser_viewer() -> None:
    env = PenaltyParallelEnv(render_mode="human")
    env.reset(seed=0)
    view = env._renderer._viser
    assert view is not None
    port = view.server.get_port()
    page = httpx.get(f"http://127.0.0.1:{port}/", timeout=10)
    assert page.status_code == 200
    robot = view.scene.robots["striker"]["root"]
    s = env.trial.state()
    assert tuple(robot.position[:2]) == pytest.approx((s.striker.x, s.striker.y))
    env.step({"striker": np.array([1.0, 0.0, 0.0, 0.0]), "keeper": np.zeros(4)})
    env.step({"striker": np.array([1.0, 0.0, 0.0, 0.0]), "keeper": np.zeros(4)})
    s = env.trial.state()
    assert tuple(robot.position[:2]) == pytest.approx((s.striker.x, s.striker.y))
    env.close()
    assert env._renderer._viser is None


def test_observations_outside_the_box_are_clipped_into_it() -> None:
    env = PenaltyParallelEnv()
    env.reset(seed=0)
    so = env.trial.observation(Role.STRIKER)
    far = so._replace(own=so.own._replace(x=25.0), ball_velocity=so.ball_velocity._replace(y=-12.0))
    v = observation_vector(far)
    assert env.observation_space("striker").contains(v)
    assert v[0] == 20.0 and v[9] == -10.0
    assert np.array_equal(np.delete(v, [0, 9]), np.delete(observation_vector(so), [0, 9]))


def test_a_strategic_opponent_sees_as_in_a_tournament() -> None:
    striker, keeper = make_agent("feint"), make_agent("strategic")
    config = config_for(striker, keeper)  # the tournament's: exact sensing for the asking side
    assert config.keeper_sensing.full_visibility and not config.striker_sensing.full_visibility
    played = next(iter_set(striker, keeper, 1, 9, config))
    env = gym.make(arena_env.STRIKER_ID, opponent="strategic")
    assert env.unwrapped.episode.config == config  # type: ignore[attr-defined]
    env.reset(seed=9)
    for a in played.trace.actions("striker"):
        env.step(action_vector(a, Role.STRIKER))
    assert env.unwrapped.trial.trace.flat == played.trace.flat  # type: ignore[attr-defined]
