"""The learning harness (issue 13): paired intervals, blocks, controls, determinism."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from agents.bis.striker import BisStriker
from agents.registry import make_agent
from arena_core.rollout import iter_set
from arena_core.types import Role, TrialConfig
from tests.tournament.conftest import arena
from tournament.learning import (
    Cell,
    mean_interval,
    paired_difference,
    striker_pair,
    tournament_spec,
)
from tournament.sets import SetRecord


def test_paired_interval_on_a_hand_made_table() -> None:
    # d = [0.1, 0, 0.2, -0.1]: mean 0.05, sd sqrt(0.05 / 3) = 0.129099,
    # t(0.975, 3) = 3.182446, half width 3.182446 * 0.129099 / 2 = 0.205427.
    a = [0.6, 0.5, 0.7, 0.4]
    b = [0.5, 0.5, 0.5, 0.5]
    i = paired_difference(a, b)
    assert i.mean == pytest.approx(0.05)
    assert i.low == pytest.approx(0.05 - 0.205427, abs=1e-6)
    assert i.high == pytest.approx(0.05 + 0.205427, abs=1e-6)
    assert i.n == 4 and not i.above_zero
    assert paired_difference([0.6, 0.7, 0.65], [0.5, 0.5, 0.5]).above_zero
    with pytest.raises(ValueError, match="differ in length"):
        paired_difference([0.1], [0.1, 0.2])
    one = mean_interval([0.3])
    assert one.mean == 0.3 and math.isnan(one.low)
    assert one.to_json() == {"mean": 0.3, "ci95": [None, None], "n": 1}


def _set(striker: str, index: int, outcomes: str) -> SetRecord:
    outs = tuple("goal" if c == "g" else "saved" for c in outcomes)
    return SetRecord("t", 0, striker, "hag", index, index, outs, (), None, 0.0)


def test_cell_blocks_effect_and_rise() -> None:
    # Two sets of 10 trials (two blocks of 5).
    learn = (_set("bis", 0, "sssss" + "ggggs"), _set("bis", 1, "gssss" + "ggggg"))
    control = (
        _set("bis:no-update", 0, "gssss" + "gssss"),
        _set("bis:no-update", 1, "gssss" + "ggsss"),
    )
    c = Cell("default", "hag", learn, control)
    assert c.rates("learn") == [0.4, 0.6]
    assert c.effect().mean == pytest.approx(((0.4 - 0.2) + (0.6 - 0.3)) / 2)
    blocks = c.blocks("learn")
    assert [b.mean for b in blocks] == pytest.approx([0.1, 0.9])
    assert c.rise("learn").mean == pytest.approx(((0.8 - 0.0) + (1.0 - 0.2)) / 2)
    assert c.rise("control").mean == pytest.approx(((0.2 - 0.2) + (0.4 - 0.2)) / 2)
    assert [b.mean for b in c.block_effect()] == pytest.approx([-0.1, 0.6])


def test_controls_leave_out_learning_only_parts() -> None:
    assert striker_pair("default") == ("bis", "bis:no-update")
    assert striker_pair("mean") == ("bis:mean", "bis:mean+no-update")
    assert striker_pair("m8+exec-dt") == ("bis:m8+exec-dt", "bis:no-update")
    assert striker_pair("fine+m8") == ("bis:fine+m8", "bis:fine+no-update")
    spec = tournament_spec(["default", "m8"], ["hag"], 2, 3, 0)
    assert spec.strikers == ("bis", "bis:no-update", "bis:m8")


def test_a_learning_only_part_changes_nothing_without_updates() -> None:
    cfg = TrialConfig(time_limit_s=20.0)
    runs = []
    for name in ("bis:no-update", "bis:m8+exec-dt+no-update"):
        s, k = make_agent(name, Role.STRIKER), make_agent("hag", Role.KEEPER)
        outs = [p.result.outcome for p in iter_set(s, k, 2, 11, cfg, keep_annotations=False)]
        assert isinstance(s, BisStriker)
        runs.append((outs, s.diagnostics))
    assert runs[0] == runs[1]


def test_harness_is_deterministic_and_diagnostics_replay_the_sets(tmp_path: Path) -> None:
    args = ["experiment", "learning", "--variants", "default", "--keepers", "hag"]
    args += ["--sets", "2", "--trials", "3", "--seed", "5", "--workers", "1", "--no-progress"]
    docs = []
    for run in ("a", "b"):
        out = tmp_path / f"{run}.json"
        r = arena(*args, "--db", str(tmp_path / f"{run}.sqlite3"), "--json", str(out))
        assert r.returncode == 0, r.stderr
        docs.append(json.loads(out.read_text()))
    assert docs[0] == docs[1]
    cell = docs[0]["cells"][0]
    assert cell["strikers"] == ["bis", "bis:no-update"] and cell["sets"] == 2
    assert len(cell["blocks_learn"]) == 1  # 3 trials: one (short) block
    r = arena(
        *args,
        "--db",
        str(tmp_path / "a.sqlite3"),
        "--diagnostics",
        "2",
        "--out",
        str(tmp_path / "md"),
        "--json",
        "-",
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["cells"] == docs[0]["cells"]  # read back, not replayed differently
    assert [d["outcomes_match_stored_sets"] for d in doc["diagnostics"]] == [True, True]
    text = (tmp_path / "md" / "learning.md").read_text()
    assert "| default | hag |" in text and (tmp_path / "md" / "learning_default.png").exists()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--variants", "nope"], "unknown bis variant 'nope'"),
        (["--keepers", "hag,,strategic"], "--keepers has an empty name"),
        (["--variants", "mean,mean"], "--variants names one twice"),
        (["--sets", "2", "--diagnostics", "3"], "--diagnostics 3 is more than --sets 2"),
    ],
)
def test_bad_arguments_are_one_line(extra: list[str], message: str, tmp_path: Path) -> None:
    r = arena("experiment", "learning", "--db", str(tmp_path / "x.sqlite3"), *extra)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and message in r.stderr
