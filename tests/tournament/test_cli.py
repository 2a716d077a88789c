from __future__ import annotations

import json
from pathlib import Path

import pytest

from .conftest import arena

BASE = (
    "--sets",
    "2",
    "--trials",
    "6",
    "--seed",
    "3",
    "--time-limit",
    "15",
    "--no-progress",
    "--workers",
    "1",
)


def test_single_pairing_json_form_and_identical_reruns(tmp_path: Path) -> None:
    args = ("tournament", "--striker", "feint", "--keeper", "hag", *BASE, "--json", "-")
    first = arena(*args, "--db", str(tmp_path / "a.sqlite3"))
    second = arena(*args, "--db", str(tmp_path / "b.sqlite3"))
    again = arena(*args, "--db", str(tmp_path / "a.sqlite3"))  # replayed over its own records
    assert first.returncode == 0, first.stderr
    assert first.stdout == second.stdout == again.stdout
    data = json.loads(first.stdout)
    assert list(data) == [
        "striker", "keeper", "seed", "sets", "success_rate_mean", "success_rate_std",
        "block_size", "block_rates",
    ]  # fmt: skip
    assert (data["striker"], data["keeper"], data["seed"], data["block_size"]) == (
        "feint",
        "hag",
        3,
        5,
    )
    assert [s["index"] for s in data["sets"]] == [0, 1]
    for s in data["sets"]:
        assert set(s) == {"index", "goals", "trials", "outcomes"}
        assert s["trials"] == len(s["outcomes"]) == 6
        assert s["goals"] == s["outcomes"].count("goal")
    rates = [s["goals"] / 6 for s in data["sets"]]
    assert data["success_rate_mean"] == pytest.approx(sum(rates) / 2, abs=1e-6)
    # Sample std of two values: |r0 - r1| / sqrt(2).
    assert data["success_rate_std"] == pytest.approx(abs(rates[0] - rates[1]) / 2**0.5, abs=1e-6)
    # Block 0 is trials 1-5, block 1 is trial 6 alone; each averaged over the sets.
    b0 = sum(s["outcomes"][:5].count("goal") / 5 for s in data["sets"]) / 2
    b1 = sum(s["outcomes"][5:].count("goal") for s in data["sets"]) / 2
    assert data["block_rates"] == [pytest.approx(b0), pytest.approx(b1)]


def test_field_of_pairings_json_and_report(tmp_path: Path) -> None:
    res = arena(
        "tournament", "--striker", "feint,corner", "--keeper", "hag,strategic", *BASE,
        "--db", str(tmp_path / "a.sqlite3"), "--json", "-", "--report", str(tmp_path / "rep"),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert list(data) == ["seed", "pairings", "summary"]
    assert [(p["striker"], p["keeper"]) for p in data["pairings"]] == [
        ("feint", "hag"), ("feint", "strategic"), ("corner", "hag"), ("corner", "strategic")
    ]  # fmt: skip
    rows = data["summary"]["pairings"]
    for p, row in zip(data["pairings"], rows, strict=True):
        assert row["goals"] == sum(s["goals"] for s in p["sets"])
        lo, hi = row["wilson95"]
        assert lo <= row["success_rate"] <= hi
    ratings = data["summary"]["ratings"]
    assert {r["name"] for r in ratings["strikers"]} == {"feint", "corner"}
    assert {r["name"] for r in ratings["keepers"]} == {"hag", "strategic"}
    md = (tmp_path / "rep" / "tournament.md").read_text()
    assert "| feint |" in md and "strategic" in md
    for png in ("success_rates.png", "learning_curves.png"):
        assert 0 < (tmp_path / "rep" / png).stat().st_size < 200_000


def test_config_files_toml_and_json(tmp_path: Path) -> None:
    toml = tmp_path / "t.toml"
    toml.write_text(
        'name = "cfg"\nstrikers = ["feint"]\nkeepers = ["hag", "strategic"]\n'
        "sets = 1\ntrials = 2\nseed = 4\ntime_limit_s = 10\n"
    )
    js = tmp_path / "t.json"
    js.write_text(json.dumps({"strikers": "feint", "keepers": "hag,strategic", "sets": 1,
                              "trials": 2, "seed": 4, "time_limit_s": 10}))  # fmt: skip
    one = ("--workers", "1", "--json", "-")
    a = arena("tournament", "--config", str(toml), "--db", str(tmp_path / "a.db"), *one)
    b = arena("tournament", "--config", str(js), "--db", str(tmp_path / "b.db"), *one)
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    assert a.stdout == b.stdout
    assert "tournament cfg:" in a.stderr
    # Resume by name alone: the spec is read back from the database.
    c = arena(
        "tournament", "--resume", "--name", "cfg", "--db", str(tmp_path / "a.db"), "--json", "-"
    )
    assert c.returncode == 0, c.stderr
    assert c.stdout == a.stdout and "0 sets played, 2 already stored" in c.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--striker", "nobody", "--keeper", "hag"), "unknown agent 'nobody'"),
        (("--striker", "feint", "--keeper", "corner"), "cannot play keeper"),
        (("--striker", "feint,", "--keeper", "hag"), "empty agent name"),
        (("--striker", "feint,feint", "--keeper", "hag"), "named twice"),
        (("--striker", "feint", "--keeper", "strategic:psychic"), "unknown variant"),
        (("--striker", "feint", "--keeper", "hag", "--sets", "0"), "must be >= 1"),
        (("--striker", "feint", "--keeper", "hag", "--trials", "many"), "not a whole number"),
        (("--striker", "feint", "--keeper", "hag", "--seed", "-1"), "must be >= 0"),
        (("--striker", "feint", "--keeper", "hag", "--time-limit", "nan"), "seconds"),
        (("--striker", "feint", "--keeper", "hag", "--workers", "0"), "must be >= 1"),
        (("--striker", "feint", "--keeper", "hag", "--address", "x:1"), "needs --backend ray"),
        (("--striker", "feint", "--keeper", "hag", "--backend", "mpi"), "invalid choice"),
        (("--striker", "feint"), "both --striker and --keeper"),
        ((), "give --striker and --keeper"),
        (("--resume", "--name", "nothing-here"), "no tournament named"),
        (("--config", "/nonexistent.toml"), "cannot read"),
    ],
)
def test_bad_arguments_give_one_line_and_status_2(
    args: tuple[str, ...], message: str, tmp_path: Path
) -> None:
    res = arena("tournament", *args, "--db", str(tmp_path / "x.sqlite3"), "--no-progress")
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("arena: error: "), res.stderr
    assert message in lines[0]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("strikers = [\n", "not valid TOML"),
        ('strikers = ["feint"]\n', "missing 'keepers'"),
        (
            'strikers = ["feint"]\nkeepers = ["hag"]\nsets = "ten"\n',
            "'sets' must be a whole number",
        ),
        ('strikers = ["feint"]\nkeepers = ["hag"]\nplayers = 3\n', "unknown key 'players'"),
        ('strikers = 3\nkeepers = ["hag"]\n', "must be a list of agent names"),
    ],
)
def test_corrupt_config_files(text: str, message: str, tmp_path: Path) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    res = arena("tournament", "--config", str(cfg), "--db", str(tmp_path / "x.sqlite3"))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr


def test_config_and_names_together_are_refused(tmp_path: Path) -> None:
    cfg = tmp_path / "t.json"
    cfg.write_text('{"strikers": ["feint"], "keepers": ["hag"]}')
    res = arena(
        "tournament", "--config", str(cfg), "--striker", "feint", "--db", str(tmp_path / "x")
    )
    assert res.returncode == 2 and "not both" in res.stderr
