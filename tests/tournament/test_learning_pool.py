"""Issue 13: cells played by separate commands, in separate databases, pair up by set seed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from arena_cli import main as cli
from tournament.learning import cells, pooled_sets
from tournament.plan import TournamentSpec
from tournament.sets import SetRecord
from tournament.store import Records


def _store(path: Path, name: str, spec: TournamentSpec, rows: list[tuple[str, int, str]]) -> None:
    with Records(path) as records:
        records.begin(name, spec, fresh=False)
        records.store(
            [
                SetRecord(
                    name,
                    spec.strikers.index(striker),
                    striker,
                    "hag",
                    i,
                    1000 + i,
                    tuple("goal" if c == "g" else "saved" for c in outs),
                    (),
                    None,
                    0.0,
                )
                for striker, i, outs in rows
            ]
        )


def test_pooled_sets_pair_a_learner_with_a_control_stored_elsewhere(tmp_path: Path) -> None:
    a, b = tmp_path / "a.sqlite3", tmp_path / "b.sqlite3"
    control = TournamentSpec(("bis", "bis:no-update"), ("hag",), 2, 4, 7)
    _store(a, "t-old", control, [("bis:no-update", 0, "ggss"), ("bis:no-update", 1, "gsss")])
    # The learner alone, in another database; a set of another seed and a third set are ignored.
    _store(b, "t-new", TournamentSpec(("bis:m8",), ("hag",), 3, 4, 7), [
        ("bis:m8", 0, "gggs"), ("bis:m8", 1, "ggss"), ("bis:m8", 2, "gggg"),
    ])  # fmt: skip
    _store(b, "t-other", TournamentSpec(("bis:m8",), ("hag",), 2, 4, 8), [("bis:m8", 0, "ssss")])
    limited = TournamentSpec(("bis:m8",), ("hag",), 2, 4, 7, time_limit_s=5.0)
    _store(b, "t-limited", limited, [("bis:m8", 1, "ssss")])
    pooled = pooled_sets([a, b], seed=7, trials=4, sets=2)
    assert [(s.striker, s.set_index) for s in pooled] == [
        ("bis:m8", 0), ("bis:m8", 1), ("bis:no-update", 0), ("bis:no-update", 1),
    ]  # fmt: skip
    (cell,) = cells(["m8"], ["hag"], pooled)
    assert cell.rates("learn") == [0.75, 0.5] and cell.rates("control") == [0.5, 0.25]
    assert cell.effect().mean == pytest.approx(0.25)


def test_a_pairing_stored_twice_must_agree(tmp_path: Path) -> None:
    a, b = tmp_path / "a.sqlite3", tmp_path / "b.sqlite3"
    spec = TournamentSpec(("bis:no-update",), ("hag",), 1, 4, 7)
    _store(a, "t-1", spec, [("bis:no-update", 0, "ggss")])
    _store(b, "t-2", spec, [("bis:no-update", 0, "ggss")])
    assert len(pooled_sets([a, b], 7, 4, 1)) == 1  # the same set twice is one set
    _store(b, "t-3", spec, [("bis:no-update", 0, "gggs")])
    with pytest.raises(ValueError, match="bis:no-update vs hag, set 0: stored twice with"):
        pooled_sets([a, b], 7, 4, 1)


def test_pool_command_writes_the_harness_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a = tmp_path / "a.sqlite3"
    spec = TournamentSpec(("bis:u3", "bis:u3+no-update"), ("hag",), 2, 4, 7)
    _store(a, "t-1", spec, [
        ("bis:u3", 0, "gggs"), ("bis:u3", 1, "gggg"),
        ("bis:u3+no-update", 0, "ggss"), ("bis:u3+no-update", 1, "gggs"),
    ])  # fmt: skip
    out = tmp_path / "pool.json"
    pool = ["experiment", "learning-pool", str(a), "--variants", "u3", "--keepers", "hag"]
    args = [*pool, "--sets", "2", "--trials", "4"]
    assert cli.main([*args, "--seed", "7", "--json", str(out), "--out", str(tmp_path / "md")]) == 0
    (cell,) = json.loads(out.read_text())["cells"]
    assert cell["strikers"] == ["bis:u3", "bis:u3+no-update"] and cell["sets"] == 2
    assert cell["effect"]["mean"] == pytest.approx(0.25)
    assert "u3 vs hag: 2 sets, learning 87.5%" in capsys.readouterr().out
    assert "| u3 | hag |" in (tmp_path / "md" / "learning.md").read_text()
    assert cli.main([*args, "--seed", "8"]) == 0  # no sets of that seed: no cells, no error
    assert "vs hag" not in capsys.readouterr().out


def test_pool_command_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a, b = tmp_path / "a.sqlite3", tmp_path / "b.sqlite3"
    spec = TournamentSpec(("bis:no-update",), ("hag",), 1, 4, 7)
    _store(a, "t-1", spec, [("bis:no-update", 0, "ggss")])
    _store(b, "t-2", spec, [("bis:no-update", 0, "gggs")])
    pool = ["experiment", "learning-pool", "--variants", "u3", "--sets", "1", "--trials", "4"]
    with pytest.raises(SystemExit) as e:
        cli.main([*pool, str(tmp_path / "none.sqlite3")])
    assert e.value.code == 2 and "no such database" in capsys.readouterr().err
    assert cli.main([*pool, "--seed", "7", str(a), str(b)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("arena: error: bis:no-update vs hag, set 0: stored twice with")
