"""A recording plays at the game's speed: ``render_fps`` follows ``ticks_per_step``."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import pytest

import arena_env
from arena_core.types import TrialConfig
from arena_env.episode import render_fps


@pytest.mark.parametrize(("k", "fps"), [(1, 50), (5, 10), (3, 50 / 3)])
def test_render_fps_is_the_control_rate_over_ticks_per_step(k: int, fps: float) -> None:
    env = gym.make(arena_env.KEEPER_ID, ticks_per_step=k)
    assert env.metadata["render_fps"] == pytest.approx(fps)
    assert isinstance(env.metadata["render_fps"], int) == (k != 3)
    env.close()
    par = arena_env.parallel_env(ticks_per_step=k)
    assert par.metadata["render_fps"] == pytest.approx(fps)
    # the class's metadata is left alone
    assert type(env.unwrapped).metadata["render_fps"] == 50


def test_render_fps_of_another_control_rate() -> None:
    assert render_fps(dataclasses.replace(TrialConfig(), control_dt=0.01), 4) == 25
