"""The study's data rule, exports and report on a hand-made database (tests/tournament/study_db.py).

Hand-worked numbers:
- hcs-vs-hag, per person: P01 1/5, P02 2/5 (its goal with the seat not held is out),
  P03 4/5 (a block resumed in a second match; a conceded trial is data, not a goal):
  rates .2, .4, .8, mean 46.667%, sd sqrt((.0711 + .0044 + .1111) / 2) = 30.551%.
  The bootstrap of the mean of three values: each extreme mean (all .2 or all .8) has
  probability 1/27 = 3.7% > 2.5%, so the percentile interval is exactly [20%, 80%].
- bis-vs-person, per run: 4/10 and 6/10, mean 50%, sd 14.142%; resampled means are
  .4, .5, .6 with probabilities 1/4, 1/2, 1/4: interval [40%, 60%].
- figure 7, blocks of 5 over the two runs: trials 1-5 .6 and .2 (mean 40%, [20, 60]),
  trials 6-10 .2 and 1.0 (mean 60%, [20, 100]).
"""

from __future__ import annotations

import csv
import io
import json
import math
import sqlite3
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from scipy import stats

from server.study_data import (
    DATA_TRIAL_SQL,
    PARTICIPANT_COLUMNS,
    TRIAL_COLUMNS,
    is_data_trial,
    participant_rows,
    trial_rows,
)
from tests.flows.readme import readme_argv
from tests.loopback import start_serve_process
from tests.tournament.study_db import STUDY_COLUMNS, build_study_db
from tournament.study_report import study_report
from tournament.study_stats import mean_interval

TOKEN = "study-token"
REPO = Path(__file__).resolve().parents[2]


def run(argv: list[str], cwd: Path = REPO) -> subprocess.CompletedProcess[str]:
    return subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=cwd)


@pytest.fixture(scope="module")
def db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_study_db(tmp_path_factory.mktemp("study") / "records.sqlite3")


@pytest.fixture
def conn(db: Path) -> Iterator[sqlite3.Connection]:
    c = sqlite3.connect(db)
    c.row_factory = sqlite3.Row
    yield c
    c.close()


def test_the_data_rule() -> None:
    assert is_data_trial({"participant": "P1", "study_practice": 0, "seat_held": 1})
    assert is_data_trial({"participant": "P1", "study_practice": None, "seat_held": None})
    assert not is_data_trial({"participant": None, "study_practice": 0, "seat_held": 1})
    assert not is_data_trial({"participant": "P1", "study_practice": 1, "seat_held": 1})
    assert not is_data_trial({"participant": "P1", "study_practice": 0, "seat_held": 0})


def test_sql_fragment_and_rows_agree(conn: sqlite3.Connection) -> None:
    sql = (
        "SELECT t.match_id, t.idx FROM trials t JOIN matches m ON m.id = t.match_id"
        f" WHERE {DATA_TRIAL_SQL}"
    )
    by_sql = {(r[0], r[1]) for r in conn.execute(sql)}
    rows = trial_rows(conn)
    assert by_sql == {(r["match_id"], r["match_trial"]) for r in rows if r["data"]}
    assert len(rows) == 38 and len(by_sql) == 35  # 2 practice, 1 seat not held, 3 exhibition


def test_trial_table(conn: sqlite3.Connection) -> None:
    rows = trial_rows(conn)
    assert all(list(r) == list(TRIAL_COLUMNS) for r in rows)
    p03 = [r for r in rows if r["participant"] == "P03"]
    assert [r["trial"] for r in p03] == [0, 1, 2, 3, 4]  # the resumed match continues at 3
    assert [r["outcome"] for r in p03][-1] == "conceded" and p03[-1]["success"] == 0
    p02 = [r for r in rows if r["participant"] == "P02"]
    assert [r["data"] for r in p02] == [1, 1, 1, 1, 1, 0] and p02[-1]["seat_held"] == 0
    p04 = [r for r in rows if r["participant"] == "P04"]
    assert {r["role"] for r in p04} == {"keeper"} and {r["opponent"] for r in p04} == {"bis"}
    assert p04[0]["templates_sha256"] == "0" * 12


def test_participant_summary(conn: sqlite3.Connection) -> None:
    people = {(p["participant"], p["condition"]): p for p in participant_rows(trial_rows(conn))}
    assert list(next(iter(people.values()))) == list(PARTICIPANT_COLUMNS)
    assert people["P01", "hcs-vs-hag"]["practice_trials"] == 2
    assert people["P01", "hcs-vs-hag"]["success_rate"] == 0.2
    assert people["P02", "hcs-vs-hag"]["excluded_trials"] == 1
    assert people["P03", "hcs-vs-hag"]["blocks"] == 1  # two matches, one block
    assert people["P03", "hcs-vs-hag"]["conceded"] == 1
    assert (people["P04", "bis-vs-person"]["blocks"], people["P04", "bis-vs-person"]["goals"]) == (
        2,
        10,
    )


def test_table1_by_hand(conn: sqlite3.Connection) -> None:
    rep = study_report(conn).to_json()
    assert (rep["trials_read"], rep["data_trials"]) == (38, 35)
    assert (rep["practice_trials"], rep["excluded_trials"]) == (2, 1)
    rows = {r["condition"]: r for r in rep["table1"]}
    hcs = rows["hcs-vs-hag"]
    assert (hcs["unit"], hcs["n"], hcs["goals"], hcs["trials"]) == ("participant", 3, 7, 15)
    assert hcs["mean_pct"] == pytest.approx(46.6667, abs=1e-3)
    assert hcs["sd_pct"] == pytest.approx(
        100 * math.sqrt((0.0711111 + 0.0044444 + 0.1111111) / 2), abs=1e-3
    )
    assert hcs["ci95_pct"] == [20.0, 80.0] and hcs["ci_method"].startswith("bootstrap")
    assert hcs["paper"]["mean_pct"] == 40.67 and hcs["paper"]["sd_pct"] == 20.60
    bis = rows["bis-vs-person"]
    assert (bis["unit"], bis["n"], bis["goals"], bis["trials"]) == ("run", 2, 10, 20)
    assert (bis["mean_pct"], bis["sd_pct"]) == (50.0, pytest.approx(14.1421, abs=1e-3))
    assert bis["ci95_pct"] == [40.0, 60.0]
    assert bis["paper"]["label"] == "ISS vs EHCG" and bis["paper"]["mean_pct"] == 36.80


def test_figures_by_hand(conn: sqlite3.Connection) -> None:
    rep = study_report(conn)
    pts = rep.to_json()["figure7"]["bis-vs-person"]
    assert [(p["trials"], p["runs"], p["mean_pct"]) for p in pts] == [
        ([1, 5], 2, 40.0),
        ([6, 10], 2, 60.0),
    ]
    assert [p["ci95_pct"] for p in pts] == [[20.0, 60.0], [20.0, 100.0]]
    # figure 8: every data trial's stored d*, every 0.1 s up to the kick (trial i: 6 + i rows)
    assert {c: len(s) for c, s in rep.figure8.items()} == {"bis-vs-person": 20, "hcs-vs-hag": 15}
    first = rep.figure8["hcs-vs-hag"][0]
    assert first == tuple((round(0.1 * k, 4), round(0.05 * k, 4)) for k in range(6))


def test_intervals_by_the_sample() -> None:
    one = mean_interval([0.4], 2, 5)  # one unit: Wilson over its trials
    assert one is not None and one.method.startswith("wilson")
    z = 1.959964
    centre = (0.4 + z * z / 10) / (1 + z * z / 5)
    half = z * math.sqrt(0.4 * 0.6 / 5 + z * z / 100) / (1 + z * z / 5)
    assert (one.low, one.high) == (
        pytest.approx(centre - half, abs=1e-5),
        pytest.approx(centre + half, abs=1e-5),
    )
    values = [0.4] * 10 + [0.6] * 10  # 20 units: Student's t
    iv = mean_interval(values, 10, 20)
    assert iv is not None and iv.method == "student-t"
    sd = math.sqrt(20 * 0.01 / 19)
    h = stats.t.ppf(0.975, 19) * sd / math.sqrt(20)
    assert (iv.mean, iv.sd) == (pytest.approx(0.5), pytest.approx(sd))
    assert (iv.low, iv.high) == (pytest.approx(0.5 - h), pytest.approx(0.5 + h))
    assert mean_interval([], 0, 0) is None


def test_cli_report_and_export(db: Path, tmp_path: Path) -> None:
    """README examples 48 (report) and 73 (export), as written, on the hand-made records."""
    out = tmp_path / "study-report"
    js = out / "report.json"
    subs = {"data/study.sqlite3": str(db), "data/study-report": str(out)}
    done = run(readme_argv(48, subs=subs))
    assert done.returncode == 0, done.stderr
    assert "hcs-vs-hag: 7/15, 46.67% ±30.55 over 3 participants" in done.stdout
    data = json.loads(js.read_text())
    assert len(data["table1"]) == 2 and data["trials_read"] == 38
    for name in ("report.md", "figure7.png", "figure8_hcs-vs-hag.png", "figure8_bis-vs-person.png"):
        assert (out / name).stat().st_size > 0
    assert (
        "| hcs-vs-hag | striker | hag | participant | 3 | 7/15 | 46.67%"
        in (out / "report.md").read_text()
    )
    export = tmp_path / "study-export"
    subs = {"data/study.sqlite3": str(db), "data/study-export": str(export)}
    done = run(readme_argv(22, subs=subs))
    assert done.returncode == 0, done.stderr
    assert "38 trials (35 data trials) of 4 participants" in done.stdout
    trials = list(csv.DictReader(io.StringIO((export / "trials.csv").read_text())))
    assert len(trials) == 38 and list(trials[0]) == list(TRIAL_COLUMNS)
    assert len((export / "participants.csv").read_text().splitlines()) == 5
    none = str(tmp_path / "none.sqlite3")
    missing = run(
        [sys.executable, "-m", "arena_cli.main", "study", "report", "--db", none, "--out", str(out)]
    )
    assert missing.returncode == 2 and "no records at" in missing.stderr


def _rate_stats(rates: list[float]) -> tuple[float, float]:
    m = sum(rates) / len(rates)
    return 100 * m, 100 * math.sqrt(sum((r - m) ** 2 for r in rates) / (len(rates) - 1))


def test_report_equals_a_recount_from_the_rest_api(db: Path, tmp_path: Path) -> None:
    """``arena serve`` on the records: the CSV over REST, recounted, gives the report's rows."""
    proc, url = start_serve_process(
        db, tmp_path / "serve.log", args=("--no-exhibition", "--admin-token", TOKEN)
    )
    subs = {"http://127.0.0.1:8000": url, "Bearer T": f"Bearer {TOKEN}"}
    try:
        refused = httpx.get(f"{url}/api/study/trials.csv")
        got = httpx.get(f"{url}/api/study/trials.csv", headers={"Authorization": f"Bearer {TOKEN}"})
        for i in (0, 1):  # README example 23, as written
            done = run(readme_argv(23, i, subs=subs), cwd=tmp_path)
            assert done.returncode == 0, done.stderr
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    assert refused.status_code == 401
    assert got.status_code == 200 and got.headers["content-type"].startswith("text/csv")
    assert (tmp_path / "trials.csv").read_text() == got.text
    people = (tmp_path / "participants.csv").read_text()
    assert len(list(csv.DictReader(io.StringIO(people)))) == 4
    rows = [r for r in csv.DictReader(io.StringIO(got.text)) if r["data"] == "1"]
    per_person: dict[str, list[int]] = {}
    per_run: dict[tuple[str, str, str], list[int]] = {}
    for r in rows:
        if r["role"] == "striker":
            per_person.setdefault(r["participant"], []).append(r["outcome"] == "goal")
        else:
            per_run.setdefault((r["participant"], r["session"], r["block"]), []).append(
                r["outcome"] == "goal"
            )
    conn = sqlite3.connect(db)
    conn.row_factory = sqlite3.Row
    table = {r["condition"]: r for r in study_report(conn).to_json()["table1"]}
    conn.close()
    for cond, groups in (("hcs-vs-hag", per_person), ("bis-vs-person", per_run)):
        m, s = _rate_stats([sum(v) / len(v) for v in groups.values()])
        assert table[cond]["n"] == len(groups)
        assert (table[cond]["mean_pct"], table[cond]["sd_pct"]) == (
            pytest.approx(m, abs=1e-4),
            pytest.approx(s, abs=1e-4),
        )


def test_a_file_from_before_the_study_columns(db: Path, tmp_path: Path) -> None:
    """Records from before protocols (no study columns, no seat_held) read as such."""
    old = tmp_path / "old.sqlite3"
    old.write_bytes(db.read_bytes())
    c = sqlite3.connect(old)
    c.execute("DROP INDEX IF EXISTS matches_by_study_session")
    for table, col, _ in STUDY_COLUMNS:
        c.execute(f"ALTER TABLE {table} DROP COLUMN {col}")
    c.commit()
    c.row_factory = sqlite3.Row
    rows = trial_rows(c)
    c.close()
    assert len(rows) == 38 and all(r["data"] for r in rows)  # no practice, no seat_held: data
    assert {r["condition"] for r in rows} == {"person-vs-hag", "bis-vs-person"}
    assert {r["block"] for r in rows} == {None}
