from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from arena_core.sensing import Sensor
from arena_core.trial import PenaltyTrial
from arena_core.types import Action, Pose, Role, SensingConfig, TrialConfig

QUIET = SensingConfig(
    opponent_delay_s=0.2,
    own_pose_noise=0.0,
    own_heading_noise=0.0,
    opponent_pose_noise=0.0,
    opponent_heading_noise=0.0,
    ball_noise=0.0,
    ball_velocity_noise=0.0,
)


def test_opponent_pose_arrives_late_by_the_configured_delay() -> None:
    cfg = TrialConfig(striker_sensing=QUIET, keeper_sensing=QUIET)
    trial = PenaltyTrial(cfg, seed=1)
    delay_ticks = round(0.2 / cfg.control_dt)  # 10 ticks
    seen = []
    for _ in range(60):
        seen.append(trial.observation(Role.KEEPER).opponent)
        trial.step(Action(dx=1.0, dy=0.5), Action(dy=1.0))
    xs = trial.trace.column("striker_x")
    for k in range(delay_ticks, 60):
        assert seen[k].x == pytest.approx(xs[k - delay_ticks])
    # Before the first delayed estimate arrives, the start pose is what it knows.
    assert seen[3].x == pytest.approx(xs[0])
    assert trial.observation(Role.KEEPER).opponent_delay_s == pytest.approx(0.2)


def test_full_visibility_is_exact_and_current() -> None:
    exact = SensingConfig(full_visibility=True)
    trial = PenaltyTrial(TrialConfig(keeper_sensing=exact), seed=2)
    for _ in range(30):
        trial.step(Action(dx=1.0, dtheta=0.5))
    obs = trial.observation(Role.KEEPER)
    state = trial.state()
    assert obs.opponent == state.striker
    assert obs.own == state.keeper
    assert obs.ball == state.ball
    assert obs.opponent_delay_s == 0.0
    # The striker keeps its noisy senses.
    assert trial.observation(Role.STRIKER).own != state.striker


def test_localisation_error_has_the_configured_spread_and_memory() -> None:
    cfg = SensingConfig(own_pose_noise=0.05, own_heading_noise=0.08, localisation_tau_s=1.0)
    sensor = Sensor(cfg, 0.02, np.random.default_rng(3))
    errs = np.array([sensor.localise(Pose(0.0, 0.0, 0.0)).x for _ in range(20_000)])
    assert errs.std() == pytest.approx(0.05, rel=0.15)
    # AR(1): correlation after one tau is exp(-1) = 0.37; after one tick exp(-0.02) = 0.98.
    lag = round(1.0 / 0.02)
    r_tau = np.corrcoef(errs[:-lag], errs[lag:])[0, 1]
    r_one = np.corrcoef(errs[:-1], errs[1:])[0, 1]
    assert r_tau == pytest.approx(math.exp(-1.0), abs=0.12)
    assert r_one > 0.95


def test_sensing_noise_depends_on_the_seed_only() -> None:
    def first_obs(seed: int) -> object:
        return PenaltyTrial(seed=seed).observation(Role.STRIKER)

    assert first_obs(5) == first_obs(5)
    assert first_obs(5) != first_obs(6)


def test_invalid_sensing_config_is_rejected_with_a_reason() -> None:
    bad = replace(TrialConfig(), striker_sensing=SensingConfig(opponent_delay_s=-1.0))
    with pytest.raises(ValueError, match="opponent_delay_s"):
        PenaltyTrial(bad, seed=0)
    with pytest.raises(ValueError, match="control_dt"):
        PenaltyTrial(TrialConfig(control_dt=float("nan")), seed=0)
