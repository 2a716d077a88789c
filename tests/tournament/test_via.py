"""``arena tournament --via URL``: the same tournament through a real server, same outcomes."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from server import cli
from server.tournament.plan import TournamentSpec, set_seed
from server.tournament.records import Records
from server.tournament.report import write_tournament_report
from server.tournament.results import tournament_json
from server.tournament.runner import run_tournament
from server.tournament.via import ViaError, base_url, match_spec
from tests.server.conftest import LiveServer, start_server

from .conftest import arena


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    s = start_server(tmp_path_factory.mktemp("via") / "server.sqlite3")
    yield s
    s.stop()


def _matches(server: LiveServer, tournament: str) -> list[dict[str, object]]:
    every = httpx.get(f"{server.http}/api/matches", timeout=10).json()
    return [m for m in every if m["label"].startswith(f"tournament {tournament} ")]


def test_cli_via_the_server_equals_in_process(server: LiveServer, tmp_path: Path) -> None:
    """The key test: feint,corner vs hag, 2 sets of 3, both ways: same JSON, same report."""
    spec = TournamentSpec(("feint", "corner"), ("hag",), sets=2, trials=3, seed=4, time_limit_s=15)
    res = arena(
        "tournament", "--striker", "feint,corner", "--keeper", "hag", "--sets", "2",
        "--trials", "3", "--seed", "4", "--time-limit", "15", "--workers", "2",
        "--via", server.http, "--name", "via-cli", "--db", str(tmp_path / "via.sqlite3"),
        "--json", str(tmp_path / "via.json"), "--report", str(tmp_path / "via-report"),
        "--no-progress",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    with Records(tmp_path / "local.sqlite3") as rec:
        run_tournament("via-cli", spec, rec, workers=1, progress=False)
        local = rec.sets_of("via-cli")
    want = tournament_json(spec, local)
    got = json.loads((tmp_path / "via.json").read_text())
    assert got == json.loads(json.dumps(want))
    outcomes = [o for p in got["pairings"] for s in p["sets"] for o in s["outcomes"]]
    assert len(outcomes) == 12
    local_report = write_tournament_report(tmp_path / "local-report", "via-cli", spec, local)
    assert (tmp_path / "via-report" / local_report.name).read_text() == local_report.read_text()
    # The server played one lockstep match per set, seeded with the set's seed, nothing missed.
    played = _matches(server, "via-cli")
    assert len(played) == 4
    assert {m["seed"] for m in played} == {set_seed(4, 0), set_seed(4, 1)}
    for m in played:
        assert (m["clock"], m["status"], m["end_reason"]) == ("lockstep", "ended", "set complete")
        assert m["misses"] == {"striker": 0, "keeper": 0}
        assert tuple(r["outcome"] for r in m["results"]) == next(
            s.outcomes
            for s in local
            if s.seed == m["seed"] and s.striker == m["seats"]["striker"]["agent"]
        )


def test_via_records_equal_in_process_with_d_star(server: LiveServer, tmp_path: Path) -> None:
    """Per-trial results and the d* series (read from the server's traces) match too."""
    spec = TournamentSpec(
        ("feint",), ("hag",), sets=1, trials=2, seed=11, time_limit_s=15, d_star_every_s=0.5
    )
    with Records(tmp_path / "r.sqlite3") as rec:
        run_tournament("local", spec, rec, workers=1, progress=False)
        stats = run_tournament("via", spec, rec, workers=1, progress=False, via=server.http + "/")
        local, via = rec.sets_of("local"), rec.sets_of("via")
    assert (stats.played_sets, stats.stored_sets) == (1, 1)
    assert [(s.key, s.outcomes, s.results, s.d_star) for s in via] == [
        (s.key, s.outcomes, s.results, s.d_star) for s in local
    ]
    assert via[0].d_star is not None and all(via[0].d_star), "a d* series for every trial"


def test_a_keeper_with_exact_sensing_is_refused_before_anything_runs(
    server: LiveServer, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The server gives both robots the same sensing; the strategic keeper alone gets exact
    # sensing in-process, so its outcomes through the server would differ.
    before = len(httpx.get(f"{server.http}/api/matches", timeout=10).json())
    db = tmp_path / "r.sqlite3"
    args = ["tournament", "--striker", "feint", "--keeper", "hag,strategic", "--sets", "1"]
    with pytest.raises(SystemExit) as exc:
        cli.main([*args, "--via", server.http, "--db", str(db), "--no-progress"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "keeper 'strategic' asks for exact sensing" in err
    assert len(httpx.get(f"{server.http}/api/matches", timeout=10).json()) == before
    with Records(db) as rec:
        assert rec.db.execute("SELECT COUNT(*) FROM tournament_runs").fetchone() == (0,)


def test_match_spec_carries_the_set(server: LiveServer) -> None:
    spec = TournamentSpec(("corner",), ("hag",), sets=1, trials=7, seed=3, time_limit_s=20)
    from server.tournament.plan import tasks_of

    task = tasks_of("t", spec)[0]
    m = match_spec(task)
    assert (m.trials, m.seed, m.time_limit_s, m.clock.value) == (
        7,
        set_seed(3, 0),
        20.0,
        "lockstep",
    )
    assert (m.striker.kind.value, m.keeper.kind.value) == ("remote_agent", "remote_agent")
    assert m.lockstep_deadline_s == 30.0 and not m.sensing.full_visibility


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
