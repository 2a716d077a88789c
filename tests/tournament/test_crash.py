"""An agent that crashes: one line naming it, the set and the message; finished sets stay."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from agents import registry
from agents.strikers_baseline import CornerStriker
from arena_cli import main as cli
from arena_core.geometry import FieldGeometry
from arena_core.rollout import agent_seed
from arena_core.types import Action, Observation, Role
from tournament.plan import TournamentSpec, set_seed, tasks_of
from tournament.sets import AgentCrash, play_batch, play_set
from tournament.store import Records

from .conftest import ServerProcess

SEED = 21
CRASH_SET = 1  # sets 0 and 2 play through; set 1 crashes in its trial 1


class CrashingStriker(CornerStriker):
    """The corner striker, except in set CRASH_SET of a tournament seeded SEED, where it
    raises at tick 10 of trial 1. It knows its set by the seed the set resets it with."""

    name = "crashy"

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        super().reset(geometry, role, seed)
        self.doomed = seed == agent_seed(set_seed(SEED, CRASH_SET), Role.STRIKER)
        self.trial = -1

    def start_trial(self, index: int) -> None:
        super().start_trial(index)
        self.trial = index

    def act(self, obs: Observation) -> Action:
        if self.doomed and self.trial == 1 and obs.tick == 10:
            raise RuntimeError("boom at tick 10")
        return super().act(obs)


def _broken_factory(variant: str | None) -> CornerStriker:
    raise RuntimeError("no weights file")


@pytest.fixture
def crashy() -> Iterator[str]:
    registry.register("crashy", lambda variant: CrashingStriker())
    registry.register("unbuildable", _broken_factory)
    yield "crashy"
    for name in ("crashy", "unbuildable"):
        registry._REGISTRY.pop(name, None)


def _args(db: Path, *extra: str) -> list[str]:
    return [
        "tournament", "--striker", "crashy", "--keeper", "hag", "--sets", "3", "--trials", "2",
        "--seed", str(SEED), "--time-limit", "15", "--db", str(db), "--name", "crash",
        "--no-progress", *extra,
    ]  # fmt: skip


def _stored_sets(db: Path) -> list[int]:
    with Records(db) as rec:
        return [s.set_index for s in rec.sets_of("crash")]


def _assert_one_line(err: str) -> None:
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("arena: error: "), err
    assert f"set {CRASH_SET} of crashy vs hag" in err
    assert "striker 'crashy' crashed in trial 1: RuntimeError: boom at tick 10" in err


def test_play_batch_keeps_the_sets_before_the_crash(crashy: str) -> None:
    spec = TournamentSpec((crashy,), ("hag",), sets=3, trials=2, seed=SEED, time_limit_s=15)
    tasks = tasks_of("crash", spec)
    result = play_batch(tasks)
    assert [r.set_index for r in result.records] == [0]
    assert result.failure is not None and result.failure.set_index == CRASH_SET
    assert (
        result.failure.reason
        == "striker 'crashy' crashed in trial 1: RuntimeError: boom at tick 10"
    )
    with pytest.raises(AgentCrash, match="striker 'crashy' crashed in trial 1"):
        play_set(tasks[CRASH_SET])


@pytest.mark.parametrize("workers", ["1", "2"])
def test_local_crash_is_one_line_and_keeps_the_finished_sets(
    crashy: str, workers: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / "r.sqlite3"
    assert cli.main(_args(db, "--workers", workers)) == 1
    _assert_one_line(capsys.readouterr().err)
    stored = _stored_sets(db)
    # In-process the run stops at the crash; a pool lets set 2 finish if it had started.
    assert stored == [0] if workers == "1" else stored in ([0], [0, 2])


def test_via_crash_is_one_line_and_ends_the_match(
    crashy: str,
    arena_server: ServerProcess,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    db = tmp_path / "r.sqlite3"
    assert cli.main(_args(db, "--workers", "1", "--via", arena_server.http)) == 1
    _assert_one_line(capsys.readouterr().err)
    assert _stored_sets(db) == [0]
    played = httpx.get(f"{arena_server.http}/api/matches", timeout=10).json()
    by_set = {
        m["label"].rsplit(" ", 1)[-1]: m
        for m in played
        if m["label"].startswith("tournament crash ")
    }
    assert sorted(by_set) == ["0", "1"]  # set 2 was never started
    assert by_set["0"]["end_reason"] == "set complete"
    # The crashed set's match was ended, not left playing on with neutral inputs.
    assert (by_set["1"]["status"], by_set["1"]["end_reason"]) == ("ended", "ended by admin")
    assert len(by_set["1"]["results"]) == 1


def test_an_agent_that_cannot_be_built_is_one_line(
    crashy: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [
        "tournament",
        "--striker",
        "unbuildable",
        "--keeper",
        "hag",
        "--db",
        str(tmp_path / "r"),
    ]
    with pytest.raises(SystemExit) as exc:
        cli.main(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "striker 'unbuildable' could not be built: RuntimeError: no weights file" in err
