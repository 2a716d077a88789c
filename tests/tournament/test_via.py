"""``arena tournament --via URL``: the same tournament through a real server, same outcomes."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from agents import registry
from agents.registry import make_agent
from agents.strikers_baseline import FeintStriker
from arena_cli import main as cli
from arena_core.tick import SeatNeeds
from arena_core.types import TrialConfig
from tournament.markdown import write_tournament_report
from tournament.plan import TournamentSpec, set_seed, tasks_of
from tournament.results import tournament_json
from tournament.runner import run_tournament
from tournament.sets import set_config
from tournament.store import Records
from tournament.via import ViaError, base_url, config_difference, match_spec

from .conftest import ServerProcess, arena


def _matches(server: ServerProcess, tournament: str) -> list[dict[str, Any]]:
    every = httpx.get(f"{server.http}/api/matches", timeout=10).json()
    return [m for m in every if m["label"].startswith(f"tournament {tournament} ")]


def test_cli_via_the_server_equals_in_process(arena_server: ServerProcess, tmp_path: Path) -> None:
    """The key test: feint,corner vs hag,strategic, 2 sets of 2, both ways: same JSON and report.

    The strategic keeper asks for exact sensing: the server must give it to that seat alone.
    """
    spec = TournamentSpec(
        ("feint", "corner"), ("hag", "strategic"), sets=2, trials=2, seed=4, time_limit_s=15
    )
    res = arena(
        "tournament", "--striker", "feint,corner", "--keeper", "hag,strategic", "--sets", "2",
        "--trials", "2", "--seed", "4", "--time-limit", "15", "--workers", "4",
        "--via", arena_server.http, "--name", "via-cli", "--db", str(tmp_path / "via.sqlite3"),
        "--json", str(tmp_path / "via.json"), "--report", str(tmp_path / "via-report"),
        "--no-progress",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    with Records(tmp_path / "local.sqlite3") as rec:
        run_tournament("via-cli", spec, rec, workers=1, progress=False)
        local = rec.sets_of("via-cli")
    got = json.loads((tmp_path / "via.json").read_text())
    assert got == json.loads(json.dumps(tournament_json(spec, local)))
    assert sum(len(s["outcomes"]) for p in got["pairings"] for s in p["sets"]) == 16
    local_report = write_tournament_report(tmp_path / "local-report", "via-cli", spec, local)
    assert (tmp_path / "via-report" / local_report.name).read_text() == local_report.read_text()
    # The server played one lockstep match per set, seeded with the set's seed, nothing missed.
    played = _matches(arena_server, "via-cli")
    assert len(played) == 8
    assert {m["seed"] for m in played} == {set_seed(4, 0), set_seed(4, 1)}
    for m in played:
        assert (m["clock"], m["status"], m["end_reason"]) == ("lockstep", "ended", "set complete")
        assert m["misses"] == {"striker": 0, "keeper": 0}
        seats = (m["seats"]["striker"]["agent"], m["seats"]["keeper"]["agent"])
        (mine,) = [s for s in local if s.seed == m["seed"] and (s.striker, s.keeper) == seats]
        assert tuple(r["outcome"] for r in m["results"]) == mine.outcomes


def test_via_records_equal_in_process_with_d_star(
    arena_server: ServerProcess, tmp_path: Path
) -> None:
    """Per-trial results and the d* series (read from the server's traces) match too."""
    spec = TournamentSpec(
        ("feint",), ("hag",), sets=1, trials=2, seed=11, time_limit_s=15, d_star_every_s=0.5
    )
    with Records(tmp_path / "r.sqlite3") as rec:
        run_tournament("local", spec, rec, workers=1, progress=False)
        url = arena_server.http + "/"
        stats = run_tournament("via", spec, rec, workers=1, progress=False, via=url)
        local, via = rec.sets_of("local"), rec.sets_of("via")
    assert (stats.played_sets, stats.stored_sets) == (1, 1)
    assert [(s.key, s.outcomes, s.results, s.d_star) for s in via] == [
        (s.key, s.outcomes, s.results, s.d_star) for s in local
    ]
    assert via[0].d_star is not None and all(via[0].d_star), "a d* series for every trial"


class ExactFeint(FeintStriker):
    """Registered in this process only: to the server its name is a mere label."""

    name = "exact-feint"
    seat_needs = SeatNeeds(full_visibility=True)


@pytest.fixture
def exact_feint() -> Iterator[str]:
    registry.register("exact-feint", lambda variant: ExactFeint())
    yield "exact-feint"
    registry._REGISTRY.pop("exact-feint", None)


def test_a_set_the_server_would_play_otherwise_is_an_error(
    arena_server: ServerProcess,
    exact_feint: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    # Here the striker gets exact sensing; the server, which does not know the agent, would
    # give it the noisy one. The welcome's trial config shows it before any trial is played.
    db = tmp_path / "r.sqlite3"
    args = ["tournament", "--striker", exact_feint, "--keeper", "hag", "--sets", "2",
            "--name", "exact", "--via", arena_server.http, "--db", str(db), "--no-progress",
            "--workers", "1"]  # fmt: skip
    assert cli.main(args) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "set 0 of exact-feint vs hag" in err
    assert "striker_sensing.full_visibility: server False, in-process True" in err
    with Records(db) as rec:
        assert rec.sets_of("exact") == []
    (m,) = _matches(arena_server, "exact")  # set 1 was never started
    assert (m["status"], m["end_reason"], m["results"]) == ("ended", "ended by admin", [])


def test_match_spec_carries_the_set() -> None:
    spec = TournamentSpec(("corner",), ("strategic",), sets=1, trials=7, seed=3, time_limit_s=20)
    task = tasks_of("t", spec)[0]
    striker, keeper = make_agent("corner"), make_agent("strategic")
    m = match_spec(task, striker, keeper)
    assert (m.trials, m.seed, m.time_limit_s, m.clock.value) == (
        7,
        set_seed(3, 0),
        20.0,
        "lockstep",
    )
    assert (m.striker.kind.value, m.keeper.kind.value) == ("remote_agent", "remote_agent")
    assert (m.striker.agent, m.keeper.agent) == ("corner", "strategic")
    # exact sensing comes per seat from the keeper's name, never for both robots
    assert m.lockstep_deadline_s == 30.0 and not m.sensing.full_visibility
    want = set_config(task, striker, keeper)
    assert want.keeper_sensing.full_visibility and not want.striker_sensing.full_visibility


def test_config_difference_names_the_first_setting() -> None:
    want = TrialConfig(time_limit_s=20.0)
    same = json.loads(json.dumps(dataclasses.asdict(want)))
    assert config_difference(want, same) is None
    same["keeper_sensing"]["ball_noise"] = 0.5
    same["time_limit_s"] = 60.0
    assert config_difference(want, same) == "keeper_sensing.ball_noise: server 0.5, in-process 0.01"


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("ftp://example.org", "--via needs the server's address"),
        ("http://127.0.0.1:1", "cannot reach the server at http://127.0.0.1:1"),
    ],
)
def test_bad_via_urls_give_one_line(
    url: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(
            ["tournament", "--striker", "feint", "--keeper", "hag", "--via", url,
             "--db", str(tmp_path / "r.sqlite3"), "--no-progress"]
        )  # fmt: skip
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("arena: error: ") and err.count("\n") == 1 and message in err


def test_via_urls_are_normalised() -> None:
    assert base_url("http://127.0.0.1:8000/") == "http://127.0.0.1:8000"
    assert base_url("ws://h:1/arena/") == "http://h:1/arena"
    assert base_url("wss://h") == "https://h"
    with pytest.raises(ViaError):
        base_url("127.0.0.1:8000")


def test_via_refuses_ray_and_a_stray_admin_token(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["tournament", "--striker", "feint", "--keeper", "hag", "--db", str(tmp_path / "r")]
    for extra, message in (
        (["--via", "http://127.0.0.1:1", "--backend", "ray"], "does not combine"),
        (["--admin-token", "x"], "--admin-token needs --via"),
    ):
        with pytest.raises(SystemExit) as exc:
            cli.main([*base, *extra])
        assert exc.value.code == 2 and message in capsys.readouterr().err
