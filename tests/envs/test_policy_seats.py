"""A policy function in a seat: in-process, in a tournament, over the network; same outcomes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from agents.policy import PolicyAgent, is_policy_spec, load_callable
from agents.registry import make_agent
from arena_cli.main import main
from arena_core.rollout import iter_set
from arena_core.types import Role
from tests.loopback import REPO, start_serve_process
from tournament.plan import set_seed

SPEC = "tests.envs.policies:track_ball"
FILE_SPEC = "tests/envs/policies.py:track_ball"


def arena(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "arena_cli.main", *args],
        cwd=REPO, capture_output=True, text=True, check=check, timeout=240,
    )  # fmt: skip


def in_process(keeper: str, trials: int, seed: int) -> list[tuple[str, float]]:
    striker, k = make_agent("feint"), make_agent(keeper, Role.KEEPER, policies=True)
    return [
        (p.result.outcome.value, round(p.result.duration_s, 6))
        for p in iter_set(striker, k, trials, seed)
    ]


def outcomes(trials: list[dict[str, Any]]) -> list[tuple[str, float]]:
    return [(t["outcome"], round(t["duration_s"], 6)) for t in trials]


def test_the_spec_rule() -> None:
    for name in ("bis", "bis:no-update", "human-model:7", "hag", "feint"):
        assert not is_policy_spec(name)
    for spec in (SPEC, FILE_SPEC, "pkg.mod:Class.method", "./p.py:f"):
        assert is_policy_spec(spec)
    assert not is_policy_spec("pkg.mod:")  # no function named
    assert isinstance(make_agent(SPEC, Role.KEEPER, policies=True), PolicyAgent)
    assert load_callable(FILE_SPEC)(np.zeros(13)) == load_callable(SPEC)(np.zeros(13))


def test_a_server_request_never_imports_a_policy() -> None:
    with pytest.raises(ValueError, match="command line only"):
        make_agent(SPEC, Role.KEEPER)


def test_arena_play_in_process_with_a_module_or_a_file() -> None:
    want = in_process(SPEC, 4, 11)
    assert len({o for o, _ in want}) > 1  # the policy both saves and concedes: a real check
    for spec in (SPEC, FILE_SPEC):
        out = arena("play", "--striker", "feint", "--keeper", spec, "--trials", "4",
                    "--seed", "11", "--json", "-")  # fmt: skip
        assert outcomes(json.loads(out.stdout)["trials"]) == want


def test_bad_policy_specs_are_one_line_errors(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(REPO)  # file specs are relative to the current directory
    for spec, why in (
        ("tests.envs.no_such_module:f", "no module 'tests.envs.no_such_module'"),
        ("tests.envs.policies:nothing", "has no attribute 'nothing'"),
        ("tests/envs/missing.py:f", "policy file not found"),
        ("tests.envs.policies:math", "is not callable"),
    ):
        with pytest.raises(SystemExit) as stop:
            main(["play", "--keeper", spec, "--trials", "1"])
        assert stop.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith("arena: error: ") and err.count("\n") == 1 and why in err, err


def test_a_tournament_plays_the_policy_as_in_process(tmp_path: Path) -> None:
    out = arena("tournament", "--striker", "feint", "--keeper", SPEC, "--sets", "2",
                "--trials", "3", "--seed", "4", "--workers", "2", "--no-progress",
                "--db", str(tmp_path / "t.sqlite3"), "--json", "-")  # fmt: skip
    sets = json.loads(out.stdout)["sets"]
    for s in sets:
        want = in_process(SPEC, 3, set_seed(4, s["index"]))
        assert s["outcomes"] == [o for o, _ in want]


def test_over_the_network_in_lockstep(tmp_path: Path) -> None:
    proc, url = start_serve_process(tmp_path / "arena.sqlite3", tmp_path / "serve.log")
    try:
        r = httpx.post(
            f"{url}/api/matches",
            json={
                "trials": 4,
                "clock": "lockstep",
                "seed": 11,
                "striker": {"kind": "agent", "agent": "feint"},
                "keeper": {"kind": "remote_agent", "agent": "track_ball"},
            },
            timeout=30,
        )
        assert r.status_code == 201, r.text
        match_id = r.json()["id"]
        out = arena("agent", "--agent", SPEC, "--role", "keeper",
                    "--url", f"{url}/api/matches/{match_id}", "--json", "-")  # fmt: skip
        got = json.loads(out.stdout)
        assert outcomes(got["trials"]) == in_process(SPEC, 4, 11)

        via = arena("tournament", "--striker", "feint", "--keeper", SPEC, "--sets", "1",
                    "--trials", "3", "--seed", "4", "--via", url, "--no-progress",
                    "--db", str(tmp_path / "via.sqlite3"), "--json", "-")  # fmt: skip
        [played] = json.loads(via.stdout)["sets"]
        assert played["outcomes"] == [o for o, _ in in_process(SPEC, 3, set_seed(4, 0))]

        refused = httpx.post(
            f"{url}/api/matches",
            json={"keeper": {"kind": "agent", "agent": SPEC}, "clock": "lockstep"},
            timeout=30,
        )
        assert refused.status_code in (400, 422)
        assert "command line only" in refused.text
    finally:
        proc.terminate()
        proc.wait(timeout=30)
