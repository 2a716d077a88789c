"""Tournament sets in a batch (tournament.batched_sets) against the scalar path (--no-batch)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from tournament import batched_sets
from tournament.batched_sets import batched_pair, play_batch_batched
from tournament.plan import SetTask, TournamentSpec, tasks_of, trial_batches
from tournament.results import tournament_json
from tournament.runner import SetFailed, run_tournament
from tournament.sets import play_batch
from tournament.store import Records

from .conftest import arena

# feint and corner against HAG batch; random and the strategic keeper do not.
SPEC = TournamentSpec(("feint", "corner", "random"), ("hag",), 2, 3, seed=11, time_limit_s=5.0)


def _stored(spec: TournamentSpec, db: Path, **kw: object) -> tuple[dict[str, object], list]:
    with Records(db) as rec:
        run_tournament("t", spec, rec, progress=False, **kw)  # type: ignore[arg-type]
        sets = rec.sets_of("t")
        return tournament_json(spec, sets), sets


def _plain(records: list) -> list[tuple]:
    """A record but for its elapsed time (the one field the batch shares out)."""
    return [(r.key, r.striker, r.keeper, r.outcomes, r.results, r.d_star) for r in records]


def test_which_sets_batch() -> None:
    spec = TournamentSpec(("feint", "corner", "random"), ("hag", "strategic"), 1, 1, seed=0)
    tasks = {(t.striker, t.keeper): t for t in tasks_of("t", spec)}
    assert batched_pair(tasks["feint", "hag"]) is not None
    assert batched_pair(tasks["corner", "hag"]) is not None
    assert batched_pair(tasks["random", "hag"]) is None  # draws from the set's generator
    assert batched_pair(tasks["feint", "strategic"]) is None


def test_batched_records_equal_the_scalar_ones(tmp_path: Path) -> None:
    """Every stored set (outcomes, per-trial results, the d* series) is the same either
    way, in this process and in a pool of two."""
    spec = dataclasses.replace(SPEC, d_star_every_s=0.5)
    ref_json, ref = _stored(spec, tmp_path / "scalar.sqlite3", workers=1, batch=False)
    got_json, got = _stored(spec, tmp_path / "batched.sqlite3", workers=1, batch=True)
    assert got_json == ref_json
    assert _plain(got) == _plain(ref)
    assert any(r.d_star for r in ref)  # the series were compared, not two Nones
    pool_json, pool = _stored(spec, tmp_path / "pool.sqlite3", workers=2, batch=True)
    assert pool_json == ref_json
    assert _plain(pool) == _plain(ref)


def test_play_batch_batched_keeps_the_tasks_order() -> None:
    tasks = tasks_of("t", SPEC)
    got = play_batch_batched(tasks)
    ref = play_batch(tasks)
    assert got.failure is None and ref.failure is None
    assert _plain(got.records) == _plain(ref.records)


def test_a_crash_in_the_batch_is_the_scalar_paths_failure(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """An agent that raises inside the batch: the sets are replayed one at a time, so the
    failure names the agent and the set as without the batch, and the sets before it
    are stored."""

    def boom(*args: object, **kwargs: object) -> object:
        raise RuntimeError("batch broke")

    monkeypatch.setattr(batched_sets, "_play_group", boom)
    tasks = [t for t in tasks_of("t", SPEC) if (t.striker, t.keeper) == ("feint", "hag")]
    result = play_batch_batched(tasks)  # the scalar replay plays them all
    assert result.failure is None
    assert _plain(result.records) == _plain(play_batch(tasks).records)
    bad = SetTask("t", 0, "no-such-agent", "hag", 0, 1, 2, 5.0, None)
    result = play_batch_batched([tasks[0], bad, tasks[1]])
    assert result.failure is not None and "no-such-agent" in result.failure.reason
    assert [r.key for r in result.records] == [tasks[0].key]
    with Records(tmp_path / "x.sqlite3") as rec, pytest.raises(SetFailed):
        run_tournament(
            "bad",
            TournamentSpec(("feint",), ("no-such-keeper",), 1, 2, seed=1),
            rec,
            progress=False,
        )


def test_trial_batches_never_split_a_set() -> None:
    tasks = tasks_of("t", TournamentSpec(("feint",), ("hag",), 7, 100, seed=1))
    cut = trial_batches(tasks, 256)
    assert [len(b) for b in cut] == [3, 3, 1]
    assert [t for b in cut for t in b] == tasks
    assert trial_batches([], 256) == []


def test_cli_json_is_the_same_with_and_without_no_batch(tmp_path: Path) -> None:
    args = (
        "tournament",
        "--striker",
        "feint,corner",
        "--keeper",
        "hag",
        "--sets",
        "2",
        "--trials",
        "4",
        "--seed",
        "2",
        "--time-limit",
        "8",
        "--no-progress",
        "--workers",
        "1",
        "--json",
        "-",
    )
    batched = arena(*args, "--db", str(tmp_path / "a.sqlite3"))
    scalar = arena(*args, "--no-batch", "--db", str(tmp_path / "b.sqlite3"))
    assert batched.returncode == 0, batched.stderr
    assert scalar.returncode == 0, scalar.stderr
    assert batched.stdout == scalar.stdout
    assert json.loads(batched.stdout)  # the tournament's JSON, not an empty answer
