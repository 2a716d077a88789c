"""How equation 13 measures the keeper, and how long a tactic runs (docs/bis.md, last section)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.bis.shaping import ShapingModel, ShapingParams, Step
from agents.bis.striker import BisStriker, ExecutionParams, Running
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.types import Observation, Pose, Role, Vec2
from tests.bis.small import small_templates


def _obs(t: float, own: Pose, keeper_y: float, delay: float = 0.2) -> Observation:
    return Observation(
        round(t / 0.02), t, own, Pose(4.3, keeper_y, math.pi),
        Vec2(3.2, 0.0), Vec2(0.0, 0.0), False, False, delay,
    )  # fmt: skip


def _agent(**kw: object) -> BisStriker:
    agent = BisStriker(templates=small_templates(), execution=ExecutionParams(**kw))  # type: ignore[arg-type]
    agent.reset(DEFAULT_GEOMETRY, Role.STRIKER, 0)
    agent.start_trial(0)
    return agent


def test_eq13_measures_the_keeper_estimate_of_eq4() -> None:
    # The keeper is received moving at +0.25 m/s with 0.2 s of delay. After 0.2 s of
    # track the estimate is the received y + 0.25 * 0.2 = received + 0.05 (as for eq. 4).
    agent = _agent()
    twin = _agent()  # the same observations through _keeper_now alone
    far = Pose(-3.0, 0.0, 0.0)  # nowhere near a target region: the agent shapes
    for k in range(11):
        t = 0.02 * k
        agent.act(_obs(t, far, 0.25 * t))
        est = twin._keeper_now(_obs(t, far, 0.25 * t))
        np.testing.assert_allclose(agent._keeper_est, est, atol=1e-12)
    assert agent._keeper_est[1] == pytest.approx(0.05 + 0.05, abs=1e-9)
    received = _agent(respond_on="received")
    received.act(_obs(0.0, far, 0.0))
    received.act(_obs(0.02, far, 0.005))
    assert received._keeper_est[1] == pytest.approx(0.005, abs=1e-12)


def test_eq13_response_is_the_estimates_change_per_n_bar() -> None:
    # Tactic 2 (bound m = 1) run from t = 0 to 0.5 s. Estimate y' 0.10 then 0.30:
    # m~ = (0.30 - 0.10) per 0.5 s = [0, 0.4, 0] per n-bar = 1 s, replacing [0, -1, 0].
    agent = _agent()
    assert agent.model is not None
    agent._keeper_est = np.array([4.3, 0.10, math.pi])
    agent.running = Running(Step(2, 1, 2), 0.0, [agent._keeper_est.copy()], [0.0], False)
    agent._keeper_est = np.array([4.3, 0.30, math.pi])
    agent.region = 2
    agent._complete(_obs(0.5, Pose(2.0, 0.0, 0.2), 0.0))  # received pose 0.0: not used
    np.testing.assert_allclose(agent.model.responses[2].cache, [[0, 0.4, 0]], atol=1e-12)


def test_eq13_merges_short_segments_of_a_tactic() -> None:
    assert ShapingParams().merge_short and ExecutionParams().end_early  # the defaults
    # Tactic 2: dt 0.5 s, so its demonstrated segment is 0.5 s long; m = 1.
    m = ShapingModel(small_templates(), ShapingParams(merge_short=True))
    k = [np.array([4.3, y, math.pi]) for y in (0.0, 0.02, 0.05, 0.09)]
    # 0.12 s with +0.02: shorter than 0.5 s, held; the template's response stays.
    m.update_responses(2, k[:2], [0.0, 0.12])
    np.testing.assert_allclose(m.responses[2].cache, [[0, -1.0, 0]])
    # A second run of 0.2 s with +0.03: merged 0.05 over 0.32 s, still held.
    m.update_responses(2, k[1:3], [3.0, 3.2])
    np.testing.assert_allclose(m.responses[2].cache, [[0, -1.0, 0]])
    # A third of 0.2 s with +0.04: 0.09 over 0.52 s >= 0.5 s, stored per n-bar:
    # 0.09 / 0.52 = 0.173077 m/s, and the pending segment is cleared.
    m.update_responses(2, k[2:4], [5.0, 5.2])
    np.testing.assert_allclose(m.responses[2].cache, [[0, 0.09 / 0.52, 0]], atol=1e-12)
    assert 2 not in m._pending
    # Without merging, the first 0.12 s segment alone is scaled up: 0.02 / 0.12 = 0.1667.
    plain = ShapingModel(small_templates(), ShapingParams(merge_short=False))
    plain.update_responses(2, k[:2], [0.0, 0.12])
    np.testing.assert_allclose(plain.responses[2].cache, [[0, 0.02 / 0.12, 0]], atol=1e-12)


def test_eq13_merging_keeps_full_segments_of_a_long_tactic() -> None:
    # Tactic 1: dt 2.0 s, two full 1 s segments, its last demonstrated segment 1 s long.
    m = ShapingModel(small_templates(), ShapingParams(merge_short=True))
    k = [np.array([4.3, y, math.pi]) for y in (0.0, -0.1, -0.3, -0.35)]
    m.update_responses(1, k, [0.0, 1.0, 2.0, 2.5])
    # Two 1 s segments stored as they are; the last 0.5 s is held for the next run.
    np.testing.assert_allclose(
        m.responses[1].cache, [[0, -0.25, 0], [0, -0.25, 0], [0, -0.1, 0], [0, -0.2, 0]],
        atol=1e-12,
    )  # fmt: skip
    change, span = m._pending[1]
    assert span == pytest.approx(0.5) and change[1] == pytest.approx(-0.05)


def test_tactic_end_early_or_after_its_dt() -> None:
    # Tactic 0: to striker [1, 0, 0], dt 1.0 s, mean input 0.5 (a moving tactic).
    at_target = Pose(1.0, 0.0, 0.0)
    for early, expect in ((True, True), (False, False)):
        agent = _agent(end_early=early)
        agent.running = Running(Step(0, 0, 1), 0.0, [np.zeros(3)], [0.0], False)
        # 0.3 s in, at the target pose: ends only with end_early.
        assert agent._finished(_obs(0.3, at_target, 0.0)) is expect
        # At dt = 1.0 s it ends either way.
        assert agent._finished(_obs(1.0, Pose(0.5, 0.0, 0.0), 0.0)) is True
