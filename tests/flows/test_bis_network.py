"""The BIS striker over the protocol, the way the server's users run it.

It once worked in-process and crashed every server match (numpy values in the
frames): these tests play it through `arena serve` as a process, in lockstep
(equal to in-process, trace row for row), in realtime (whole trials) and in
`arena tournament --via`.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest

from agents.registry import make_agent
from arena_core.rollout import PlayedTrial, play_set
from arena_core.types import Role
from tests.flows.conftest import Served, ServeFactory
from tests.flows.readme import local_argv, readme_argv
from tests.loopback import REPO

pytestmark = pytest.mark.slow


def run(argv: list[str], timeout_s: float = 300) -> subprocess.CompletedProcess[str]:
    res = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=timeout_s)
    assert res.returncode == 0, f"{argv}: exit {res.returncode}\n{res.stdout}\n{res.stderr}"
    return res


def in_process(trials: int, seed: int) -> list[PlayedTrial]:
    played: list[PlayedTrial] = []
    striker, keeper = make_agent("bis", Role.STRIKER), make_agent("hag", Role.KEEPER)
    play_set(striker, keeper, trials, seed, on_trial=played.append)
    return played


def remote_bis_match(served: Served, clock: str, trials: int, seed: int) -> dict[str, Any]:
    return served.create(
        trials=trials,
        clock=clock,
        seed=seed,
        striker={"kind": "remote_agent", "agent": "bis"},
        keeper={"kind": "agent", "agent": "hag"},
    )


def test_bis_in_lockstep_over_the_network_equals_in_process(arena_serve: ServeFactory) -> None:
    served = arena_serve()
    m = remote_bis_match(served, "lockstep", trials=3, seed=0)
    # README example 29, on this server's match
    argv = readme_argv(29, subs={"http://127.0.0.1:8000": served.url, "m_XXXX": m["id"]})
    argv += ["--json", "-"]
    out = json.loads(run(argv).stdout)
    assert out["end_reason"] == "set complete"
    local = in_process(3, 0)
    trials = served.get(f"/api/matches/{m['id']}/trials")
    assert [t["outcome"] for t in trials] == [p.result.outcome.value for p in local]
    for i, played in enumerate(local):
        remote = served.get(f"/api/matches/{m['id']}/trials/{i}/trace")["trace"]
        mine = json.loads(json.dumps(played.trace.to_json()))
        assert remote["columns"] == mine["columns"]
        assert remote["rows"] == mine["rows"], f"trial {i}: the traces differ"
        assert remote["events"] == mine["events"]


def test_bis_in_realtime_over_the_network_plays_whole_trials(arena_serve: ServeFactory) -> None:
    served = arena_serve()
    m = remote_bis_match(served, "realtime", trials=2, seed=5)
    argv = readme_argv(29, subs={"http://127.0.0.1:8000": served.url, "m_XXXX": m["id"]})
    out = json.loads(run([*argv, "--json", "-"], timeout_s=200).stdout)
    assert out["end_reason"] == "set complete"
    trials = served.get(f"/api/matches/{m['id']}/trials")
    assert len(trials) == 2 and all(
        t["outcome"] != "timeout" or t["duration_s"] >= 59 for t in trials
    )
    info = served.get(f"/api/matches/{m['id']}")
    assert info["end_reason"] == "set complete"
    # the BIS client's beliefs reached the trace as annotations
    trace = served.get(f"/api/matches/{m['id']}/trials/0/trace")["trace"]
    assert any(a["role"] == "striker" for a in trace["annotations"])


def test_tournament_via_the_server_with_bis_equals_in_process(
    arena_serve: ServeFactory, tmp_path: Path
) -> None:
    served = arena_serve()
    common = ["arena", "tournament", "--striker", "bis", "--keeper", "hag", "--sets", "2",
              "--trials", "2", "--seed", "3", "--time-limit", "30", "--no-progress"]  # fmt: skip
    via = run(local_argv([*common, "--via", served.url, "--json", str(tmp_path / "via.json"),
                          "--db", str(tmp_path / "via.sqlite3")]))  # fmt: skip
    assert via.returncode == 0
    here = run(local_argv([*common, "--json", str(tmp_path / "local.json"),
                           "--db", str(tmp_path / "local.sqlite3")]))  # fmt: skip
    assert here.returncode == 0
    got = json.loads((tmp_path / "via.json").read_text())
    want = json.loads((tmp_path / "local.json").read_text())
    assert (got["striker"], got["keeper"]) == ("bis", "hag")
    assert sum(len(s["outcomes"]) for s in got["sets"]) == 4
    assert got == want  # the same sets, outcomes and rates through the server as in-process
    played = [x for x in served.get("/api/matches") if x["label"].startswith("tournament")]
    assert len(played) == 2 and all(x["end_reason"] == "set complete" for x in played)
