"""The bis striker plays full sets in-process through the Agent interface alone."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from agents.bis.shaping import ShapingParams
from agents.bis.striker import BisStriker, ExecutionParams
from agents.registry import make_agent, names
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.rollout import iter_set
from arena_core.types import Observation, Outcome, Pose, Role, TrialConfig, Vec2
from tests.bis.small import small_templates

SHORT = TrialConfig(time_limit_s=15.0)


def play(spec: str, trials: int, seed: int) -> list[tuple[str, object]]:
    out = []
    for p in iter_set(make_agent(spec), make_agent("hag"), trials, seed, SHORT):
        out.append((p.result.outcome.value, p.trace.to_json()["rows"]))
    return out


def test_registered_with_variants() -> None:
    assert "bis" in names()
    for v in ("bis", "bis:no-update", "bis:random", "bis:mean"):
        assert isinstance(make_agent(v), BisStriker)
    with pytest.raises(ValueError, match="unknown bis variant"):
        make_agent("bis:nope")


def test_plays_a_set_against_hag_and_learns() -> None:
    agent = make_agent("bis")
    assert isinstance(agent, BisStriker)
    notes: list[dict[str, object]] = []
    played = []
    for p in iter_set(agent, make_agent("hag"), 3, 1, SHORT):
        played.append(p)
        notes.extend(n for _, role, n in p.trace.annotations if role == "striker")
    # Three whole trials, each ended by the referee: the result is the trace's one outcome
    # event, a kick (if any) is the trace's kick, and a trial without a kick ran to the limit.
    assert [p.result.index for p in played] == [0, 1, 2]
    for p in played:
        ends = [e for e in p.trace.events if e.kind == "outcome"]
        kicks = [e for e in p.trace.events if e.kind == "kick"]
        assert [e.detail["outcome"] for e in ends] == [p.result.outcome.value]
        assert ends[0].t == pytest.approx(p.result.duration_s)
        if kicks:
            assert p.result.kick_time_s == pytest.approx(kicks[0].t)
            assert p.result.outcome is not Outcome.TIMEOUT
        else:
            assert p.result.outcome is Outcome.TIMEOUT
            assert p.result.duration_s == pytest.approx(SHORT.time_limit_s)
    # The striker shoots: seed 1 gives one kick in three trials (a goal) against HAG.
    assert sum(p.result.kick_time_s is not None for p in played) >= 1
    assert agent.model is not None
    # Beliefs moved away from the templates during the set.
    assert agent.model.rd, "no reachability update happened"
    # Annotations: small, JSON-able, published only on change.
    assert notes and all(len(json.dumps(n)) < 2000 for n in notes)
    assert "targets" in notes[0]
    assert all(a != b for a, b in itertools.pairwise(notes))
    first = notes[0]
    for key in ("region", "region_mean", "region_cov_striker_xy", "sequence", "posterior"):
        assert key in first
    # A new set starts afresh.
    agent.reset(agent.geometry, agent.role, 0)
    assert agent.model.rd == {}


def test_same_seed_same_trace() -> None:
    assert play("bis", 2, 7) == play("bis", 2, 7)


def test_no_update_variant_does_not_learn() -> None:
    agent = make_agent("bis:no-update")
    for _ in iter_set(agent, make_agent("hag"), 1, 2, SHORT):
        pass
    assert isinstance(agent, BisStriker) and agent.model is not None
    assert agent.model.rd == {}


def _obs(t: float, keeper_y: float, delay: float = 0.2) -> Observation:
    return Observation(
        round(t / 0.02), t, Pose(3.0, 0.0, 0.0), Pose(4.3, keeper_y, math.pi),
        Vec2(3.2, 0.0), Vec2(0.0, 0.0), False, False, delay,
    )  # fmt: skip


def test_keeper_pose_is_brought_forward_by_the_delay() -> None:
    agent = BisStriker(templates=small_templates())
    agent.reset(DEFAULT_GEOMETRY, Role.STRIKER, 0)
    agent.start_trial(0)
    # The keeper is seen moving at +0.25 m/s; 0.2 s of delay puts it 0.05 m further.
    for k in range(11):
        now = agent._keeper_now(_obs(0.02 * k, 0.25 * 0.02 * k))
    assert now[1] == pytest.approx(0.05 + 0.05, abs=1e-9)  # seen at 0.05 after 0.2 s
    still = BisStriker(templates=small_templates(), execution=ExecutionParams(predict_keeper=False))
    still.reset(DEFAULT_GEOMETRY, Role.STRIKER, 0)
    still.start_trial(0)
    assert still._keeper_now(_obs(0.2, 0.05))[1] == 0.05


def test_target_region_parts() -> None:
    agent = BisStriker(templates=small_templates())
    agent.reset(DEFAULT_GEOMETRY, Role.STRIKER, 0)
    # Region 2: keeper y' mean -0.5, standard deviation 0.1. keeper_sd = 0: at least 0.5 out.
    z = np.array([2.0, 0.0, 0.2, 0.0, -0.6, 0.0])
    assert agent._keeper_in_target(z, 2)
    z[4] = -0.45
    assert not agent._keeper_in_target(z, 2)
    loose = BisStriker(ShapingParams(keeper_sd=1.0), templates=small_templates())
    loose.reset(DEFAULT_GEOMETRY, Role.STRIKER, 0)
    assert loose._keeper_in_target(z, 2)  # 0.45 >= 0.5 - 0.1
    z[4] = -0.35
    assert not loose._keeper_in_target(z, 2)
    # Heading: aim 0.4, tolerance 0.08 towards the corner, 0.04 towards the centre.
    assert agent._heading_ok(0.37, 0.4) and agent._heading_ok(0.47, 0.4)
    assert not agent._heading_ok(0.35, 0.4) and not agent._heading_ok(0.49, 0.4)
    assert agent._heading_ok(-0.37, -0.4) and not agent._heading_ok(-0.35, -0.4)
