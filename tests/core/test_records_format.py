"""arena_core/records_format.py reads the tables server/records.py creates."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from arena_core.packed_trace import pack_trace, unpack_trace
from arena_core.records_format import (
    NOT_HELD,
    UNSUCCESSFUL,
    RecordsFormatError,
    TrialFilter,
    read_trials,
)
from arena_core.trial import PenaltyTrial
from arena_core.types import Action, TrialConfig
from server.records import SCHEMA, add_missing_columns

MATCH = (
    "INSERT INTO matches (id, created_at, label, clock, trials, seed, striker_kind,"
    " keeper_kind, config_json, trial_config_json, participant, keep_traces, status)"
    " VALUES (?, ?, '', 'realtime', 2, 1, ?, 'agent', '{}', '{}', ?, 1, 'ended')"
)
TRIAL = (
    "INSERT INTO trials (match_id, idx, seed, outcome, duration_s, striker_misses,"
    " keeper_misses, ticks, annotations, trace_gz, recorded_at) VALUES (?, ?, 1, ?, 1.0,"
    " 0, 0, 3, 0, ?, 0)"
)


def _trace() -> bytes:
    trial = PenaltyTrial(TrialConfig(), seed=2)
    for _ in range(3):
        trial.step(Action(1.0), Action())
    return pack_trace(trial.trace)


def _records(path: Path, *, seat_held_column: bool) -> bytes:
    blob = _trace()
    con = sqlite3.connect(path)
    con.executescript(SCHEMA)
    if seat_held_column:
        add_missing_columns(con)
    # m_b is created first, so it is read first; m_a trial 1 keeps no trace
    con.execute(MATCH, ("m_b", 1.0, "remote_agent", None))
    con.execute(MATCH, ("m_a", 2.0, "human", "P07"))
    con.execute(TRIAL, ("m_b", 0, "save", blob))
    con.execute(TRIAL, ("m_a", 1, "goal", None))
    con.execute(TRIAL, ("m_a", 0, "save", blob))
    con.execute("INSERT INTO demonstrations VALUES ('m_a', 0, 'striker', 1, 'hand', 0)")
    con.execute("INSERT INTO demonstrations VALUES ('m_a', 0, 'keeper', 0, 'hand', 0)")
    if seat_held_column:
        con.execute("UPDATE trials SET seat_held = 1")
        con.execute("UPDATE trials SET seat_held = 0 WHERE match_id = 'm_a' AND idx = 1")
    con.commit()
    con.close()
    return blob


def test_trials_in_match_order_with_the_striker_annotation_and_seat_held(
    tmp_path: Path,
) -> None:
    blob = _records(tmp_path / "r.db", seat_held_column=True)
    con = sqlite3.connect(tmp_path / "r.db")
    got = list(read_trials(con, "r.db"))
    assert [(t.match_id, t.index) for t in got] == [("m_b", 0), ("m_a", 0), ("m_a", 1)]
    b0, a0, a1 = got
    assert (b0.seat_kind, b0.participant, b0.annotated, b0.successful) == (
        "remote_agent",
        None,
        None,
        False,  # a save, not annotated: not a success of the striker's
    )
    # annotated by hand as a success although it was saved; the keeper's row is not read
    assert (a0.seat_kind, a0.participant, a0.annotated, a0.successful) == (
        "human",
        "P07",
        True,
        True,
    )
    assert (a0.seat_held, a1.seat_held) == (True, False)
    assert a0.load_trace() == unpack_trace(blob)
    assert a1.load_trace() is None  # no trace kept
    assert TrialFilter().drop_reason(b0) == UNSUCCESSFUL
    assert TrialFilter().drop_reason(a0) is None
    assert TrialFilter(include_unsuccessful=True).drop_reason(a1) == NOT_HELD
    con.close()


def test_a_file_older_than_seat_held_reads_it_as_unknown(tmp_path: Path) -> None:
    _records(tmp_path / "old.db", seat_held_column=False)
    con = sqlite3.connect(tmp_path / "old.db")
    assert [t.seat_held for t in read_trials(con, "old.db")] == [None, None, None]
    con.close()


def test_another_database_is_refused_naming_the_missing_tables(tmp_path: Path) -> None:
    con = sqlite3.connect(tmp_path / "other.db")
    con.execute("CREATE TABLE trials (x)")
    with pytest.raises(RecordsFormatError, match=r"other\.db: .*no demonstrations, matches table"):
        list(read_trials(con, "other.db"))
    con.close()
