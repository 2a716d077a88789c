from __future__ import annotations

import dataclasses
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tournament.plan import TournamentSpec, batches, set_seed, tasks_of
from tournament.results import tournament_json
from tournament.runner import BackendError, run_tournament
from tournament.sets import play_set
from tournament.store import RecordError, Records

from .conftest import REPO, arena


def run(spec: TournamentSpec, db: Path, **kw: object) -> dict[str, object]:
    with Records(db) as rec:
        run_tournament("t", spec, rec, progress=False, **kw)  # type: ignore[arg-type]
        return tournament_json(spec, rec.sets_of("t"))


def test_parallel_equals_sequential(tiny_spec: TournamentSpec, tmp_path: Path) -> None:
    seq = run(tiny_spec, tmp_path / "a.sqlite3", workers=1)
    par = run(tiny_spec, tmp_path / "b.sqlite3", workers=2)
    assert seq == par
    pairings = seq["pairings"]
    assert isinstance(pairings, list) and len(pairings) == 4
    assert all(len(p["sets"]) == 2 for p in pairings)


def test_sets_use_seeds_derived_from_the_tournament_seed(tiny_spec: TournamentSpec) -> None:
    tasks = tasks_of("t", tiny_spec)
    assert len(tasks) == 8
    assert {t.seed for t in tasks} == {set_seed(5, i) for i in range(2)}
    assert set_seed(5, 0) != set_seed(5, 1) != set_seed(6, 1)
    # Batches never split a set and cover every set once.
    for workers in (1, 2, 5):
        cut = batches(tasks, workers)
        assert [t for b in cut for t in b] == tasks


def test_a_set_is_stored_once_however_often_it_is_played(
    tiny_spec: TournamentSpec, tmp_path: Path
) -> None:
    task = tasks_of("t", tiny_spec)[0]
    record = play_set(task)
    with Records(tmp_path / "r.sqlite3") as rec:
        rec.begin("t", tiny_spec, fresh=False)
        assert rec.store([record]) == 1
        # A retried task brings the same set back, maybe with another timing: ignored.
        assert rec.store([dataclasses.replace(record, elapsed_s=99.0), record]) == 0
        stored = rec.sets_of("t")
    assert len(stored) == 1 and stored[0].outcomes == record.outcomes
    assert stored[0].elapsed_s == record.elapsed_s


def test_resume_plays_only_missing_sets_and_rejects_another_spec(
    tiny_spec: TournamentSpec, tmp_path: Path
) -> None:
    db = tmp_path / "r.sqlite3"
    full = run(tiny_spec, db, workers=1)
    with Records(db) as rec:
        rec.db.execute("DELETE FROM tournament_sets WHERE set_index = 1")
        rec.db.commit()
        stats = run_tournament("t", tiny_spec, rec, workers=1, progress=False, resume=True)
        assert (stats.played_sets, stats.skipped_sets, stats.stored_sets) == (4, 4, 4)
        assert tournament_json(tiny_spec, rec.sets_of("t")) == full
        other = dataclasses.replace(tiny_spec, trials=4)
        with pytest.raises(RecordError, match="another spec"):
            run_tournament("t", other, rec, progress=False, resume=True)
        # Without resume the name is replayed from scratch.
        stats = run_tournament("t", other, rec, progress=False, resume=False)
        assert stats.skipped_sets == 0 and len(rec.sets_of("t")) == 8


def test_unknown_backend_is_refused(tiny_spec: TournamentSpec, tmp_path: Path) -> None:
    with Records(tmp_path / "r.sqlite3") as rec, pytest.raises(BackendError):
        run_tournament("t", tiny_spec, rec, backend="carrier-pigeon", progress=False)


def _stored_keys(db: Path, name: str) -> list[tuple[int, int, int]]:
    con = sqlite3.connect(db)
    try:
        rows = con.execute(
            "SELECT pairing, set_index, seed FROM tournament_sets WHERE tournament = ?", (name,)
        ).fetchall()
    except sqlite3.OperationalError:
        rows = []
    con.close()
    return [tuple(r) for r in rows]


STORED_SETS = "SELECT pairing, set_index, seed, elapsed_s FROM tournament_sets WHERE tournament = ?"


def test_sigkill_mid_tournament_then_resume(tmp_path: Path) -> None:
    db = tmp_path / "arena.sqlite3"
    args = [
        "tournament", "--striker", "feint,corner", "--keeper", "hag", "--sets", "6",
        "--trials", "2", "--seed", "9", "--time-limit", "15", "--workers", "1", "--no-batch",
        "--db", str(db), "--name", "killme", "--no-progress",
    ]  # fmt: skip
    # --no-batch: one set stored at a time. Batched (the default), a process stores a
    # batch of >= 256 trials as it ends, and these 24 trials are one batch.
    proc = subprocess.Popen(
        [sys.executable, "-m", "arena_cli.main", *args],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        # Polled, with a deadline generous for a loaded machine: two sets stored.
        deadline = time.monotonic() + 180
        while len(_stored_keys(db, "killme")) < 2:
            assert proc.poll() is None, f"the tournament exited early ({proc.returncode})"
            assert time.monotonic() < deadline, "no two sets stored in 180 s"
            time.sleep(0.02)
        # Hold the database's write lock: the runner can store no further set, so it is
        # killed part-way whatever the machine's speed (its next store waits on the lock).
        gate = sqlite3.connect(db, timeout=30)
        gate.execute("BEGIN IMMEDIATE")
        rows = gate.execute(STORED_SETS, ("killme",)).fetchall()
        partial = [tuple(r[:3]) for r in rows]
        assert proc.poll() is None, "the tournament ended before it was killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        gate.rollback()
        gate.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert 2 <= len(partial) < 12, "the runner should have been killed part-way"
    assert sorted(partial) == sorted(_stored_keys(db, "killme"))  # nothing half-written
    res = arena(*args, "--resume", "--json", str(tmp_path / "resumed.json"))
    assert res.returncode == 0, res.stderr
    keys = _stored_keys(db, "killme")
    assert len(keys) == len(set(keys)) == 12  # no set missing, none doubled
    assert set(partial) <= set(keys)
    # Resumed, not restarted: the sets stored before the kill are kept, not played again
    # (a set played again would record another elapsed_s).
    con = sqlite3.connect(db)
    after = {tuple(r[:3]): r[3] for r in con.execute(STORED_SETS, ("killme",))}
    con.close()
    assert all(after[tuple(r[:3])] == r[3] for r in rows)
    fresh = arena(*args[:-5], "--db", str(tmp_path / "b.sqlite3"), "--json", "-", "--no-progress")
    assert fresh.returncode == 0, fresh.stderr
    assert (tmp_path / "resumed.json").read_text() == fresh.stdout


def test_ray_backend_on_a_local_two_cpu_ray(tiny_spec: TournamentSpec, tmp_path: Path) -> None:
    try:
        import ray  # noqa: F401
    except ImportError:
        pytest.skip("Ray is not installed (pip install 'shaping-arena[ray]')")
    seq = run(tiny_spec, tmp_path / "a.sqlite3", workers=1)
    on_ray = run(tiny_spec, tmp_path / "b.sqlite3", workers=2, backend="ray")
    assert on_ray == seq
