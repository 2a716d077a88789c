"""Policy specs: ``module:function`` of a top-level module, and ``@K``, a decision every K ticks."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import arena_env
from agents.batched import batched
from agents.policy import HeldPolicyAgent, PolicyAgent, split_rate
from agents.registry import make_agent
from arena_core.rollout import iter_set
from arena_core.types import Role
from tests.envs import policies

MYPOL = """
def act(obs):
    # walk forward, dive left once the ball is struck
    return [1.0, 0.0, 0.0, 1.0 if obs[10] else 0.0]

not_callable = 3
"""


@pytest.fixture
def mypol(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    (tmp_path / "mypol.py").write_text(MYPOL)
    monkeypatch.chdir(tmp_path)  # as uvicorn: module:app from the current directory
    monkeypatch.setattr(sys, "path", list(sys.path))
    yield tmp_path
    sys.modules.pop("mypol", None)


def test_a_top_level_module_function_is_a_policy(mypol: Path) -> None:
    agent = make_agent("mypol:act", Role.KEEPER, policies=True)
    assert type(agent) is PolicyAgent and agent.name == "mypol:act"
    assert agent.policy(np.zeros(13)) == [1.0, 0.0, 0.0, 0.0]  # type: ignore[attr-defined]
    held = make_agent("mypol:act@5", Role.KEEPER, policies=True)
    assert isinstance(held, HeldPolicyAgent) and held.every == 5
    assert batched(held) is None  # a held policy plays one trial at a time in a batch


def test_what_is_neither_an_agent_nor_a_policy_is_refused_clearly(mypol: Path) -> None:
    with pytest.raises(ValueError, match="unknown agent 'mypol:act'; known"):
        make_agent("mypol:act")  # a server's request never imports it
    assert "mypol" not in sys.modules
    with pytest.raises(ValueError, match=r"unknown agent 'nomod:act': no agent 'nomod' \(known: "):
        make_agent("nomod:act", policies=True)
    with pytest.raises(ValueError, match="mypol has no attribute 'missing'"):
        make_agent("mypol:missing", policies=True)
    with pytest.raises(ValueError, match="is not callable"):
        make_agent("mypol:not_callable", policies=True)
    with pytest.raises(ValueError, match="decision rate @K is for policies"):
        make_agent("hag@5", policies=True)
    with pytest.raises(ValueError, match="decision rate @K is for policies"):
        make_agent("human-model:3@2", policies=True)
    for bad in ("mypol:act@0", "mypol:act@x", "mypol:act@1001", "tests.envs.policies:f@"):
        with pytest.raises(ValueError, match=r"whole number of ticks in 1\.\.1000"):
            make_agent(bad, policies=True)
    # names of the registry keep their meaning: a variant, never a module
    assert type(make_agent("human-model:3", Role.STRIKER, policies=True)) is not PolicyAgent


def test_split_rate() -> None:
    assert split_rate("m:f") == ("m:f", 1)
    assert split_rate("a/b.py:f@12") == ("a/b.py:f", 12)


def test_arena_play_seats_a_top_level_module(mypol: Path) -> None:
    def play(keeper: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "arena_cli.main", "play", "--keeper", keeper,
             "--trials", "2", "--seed", "3", "--json", "-"],
            cwd=mypol, capture_output=True, text=True, timeout=240,
        )  # fmt: skip

    out = play("mypol:act@2")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["keeper"] == "mypol:act@2" and len(data["trials"]) == 2
    bad = play("nomod:act")
    assert bad.returncode == 2
    assert "unknown agent 'nomod:act': no agent 'nomod'" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_a_held_policy_is_asked_at_ticks_0_k_2k() -> None:
    """By hand: with @5 the policy sees t = 0, 0.1, 0.2, ... (5 ticks of 0.02 s apart)."""
    policies.SEEN.clear()
    keeper = make_agent("tests.envs.policies:record_t@5", Role.KEEPER, policies=True)
    (played,) = iter_set(make_agent("feint"), keeper, 1, 7)
    ticks = len(played.trace.actions("keeper"))
    assert len(policies.SEEN) == -(-ticks // 5)  # ceil: tick 0 and every fifth after
    assert policies.SEEN[:4] == pytest.approx([0.0, 0.1, 0.2, 0.3])
    actions = played.trace.actions("keeper")
    for i in range(0, ticks, 5):  # each action held over its 5 ticks
        assert all(a == actions[i] for a in actions[i : i + 5])
    policies.SEEN.clear()
    every_tick = make_agent("tests.envs.policies:record_t", Role.KEEPER, policies=True)
    (again,) = iter_set(make_agent("feint"), every_tick, 1, 7)
    assert len(policies.SEEN) == len(again.trace.actions("keeper"))  # every tick without @


@pytest.mark.parametrize("k", [1, 5])
def test_a_held_policy_plays_as_the_env_it_was_trained_in(k: int) -> None:
    """A seat with ``@k`` plays trial 0 of the set as ``Keeper-v0`` with ticks_per_step=k."""
    env = gym.make(arena_env.KEEPER_ID, ticks_per_step=k)
    obs, _ = env.reset(seed=11)
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(np.asarray(policies.track_ball(obs)))
        done = terminated or truncated
    spec = "tests.envs.policies:track_ball" + ("" if k == 1 else f"@{k}")
    (played,) = iter_set(make_agent("feint"), make_agent(spec, Role.KEEPER, policies=True), 1, 11)
    trial = env.unwrapped.trial  # type: ignore[attr-defined]
    assert trial.trace.flat == played.trace.flat
    assert trial.result() == played.result
    env.close()
