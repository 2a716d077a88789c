"""The bis striker plays full sets in-process through the Agent interface alone."""

from __future__ import annotations

import itertools
import json

import pytest

from agents.bis.agent import BisStriker
from agents.registry import make_agent, names
from server.core.match import iter_set
from server.core.types import Outcome, TrialConfig

SHORT = TrialConfig(time_limit_s=15.0)


def play(spec: str, trials: int, seed: int) -> list[tuple[str, list[list[object]]]]:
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
    notes = []
    outcomes = []
    for p in iter_set(agent, make_agent("hag"), 3, 1, SHORT):
        outcomes.append(p.result.outcome)
        notes.extend(n for _, role, n in p.trace.annotations if role == "striker")
    assert all(isinstance(o, Outcome) for o in outcomes)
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
