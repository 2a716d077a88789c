"""The human-to-robot loop, README examples 35 to 41 and 43, as written, on a real server.

Trials are played on ``arena serve`` (a study participant's striker block, a
human-model subject standing in for the person at the pad, and a program in a
remote-agent seat); ``arena learn`` reads them from the server's SQLite file
and from its REST API; the learned templates then play in-process (``arena
play``), in the server's BIS seats (``arena serve --templates``, picked in the
lobby's form in headless Chromium), as a network client (``arena agent``) and
in a tournament. Every count the test checks comes from the server's records.
"""

from __future__ import annotations

import hashlib
import json
import re
import sqlite3
import subprocess
from pathlib import Path
from typing import Any

import httpx
import pytest
from playwright.sync_api import sync_playwright

from tests.chromium import CHROMIUM, CHROMIUM_ARGS
from tests.flows.conftest import Served, ServeFactory
from tests.flows.readme import local_argv, readme_argv, readme_emphasis
from tests.loopback import REPO

STUDY_TRIALS = 8
FEINT_TRIALS = 20  # README example 37


def run(
    argv: list[str], cwd: Path = REPO, timeout_s: float = 300.0
) -> subprocess.CompletedProcess[str]:
    res = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout_s)
    assert res.returncode == 0, f"{argv}: exit {res.returncode}\n{res.stdout}\n{res.stderr}"
    return res


def ref(path: Path) -> dict[str, str]:
    """What results must say of a template file: its name and the sha256 of its bytes."""
    return {"file": path.name, "sha256": hashlib.sha256(path.read_bytes()).hexdigest()[:12]}


def counts(stdout: str) -> dict[str, int]:
    """``arena learn``'s account: trials read, kept, and each reason for dropping."""
    read = re.search(r"read (\d+) trials of (\d+) matches", stdout)
    kept = re.search(r"kept (\d+) as demonstrations", stdout)
    assert read and kept, stdout
    out = {"read": int(read.group(1)), "matches": int(read.group(2)), "kept": int(kept.group(1))}
    dropped = re.search(r"dropped (\d+):", stdout)
    out["dropped"] = int(dropped.group(1)) if dropped else 0
    for n, why in re.findall(r"^  (\d+) ([^(\n]+)", stdout, re.M):
        out[why.strip()] = int(n)
    return out


def outcomes(stdout: str) -> list[tuple[str, str]]:
    """(outcome, duration) of each ``trial N ...`` line of arena play or arena agent."""
    return re.findall(r"trial +\d+ +(\w+) +duration +([\d.]+)s", stdout)


def play_seat(s: Served, match: dict[str, Any], role: str, agent: str) -> str:
    """A program in an open seat, with the seat's token (a stand-in for a person)."""
    token = match["seats"][role]["token"]
    url = f"{s.url}/api/matches/{match['id']}"
    argv = ["arena", "agent", "--agent", agent, "--role", role, "--url", url, "--token", token]
    return run(local_argv(argv)).stdout


@pytest.mark.slow
def test_trials_played_on_the_server_teach_bis_which_then_plays_people_and_hag(
    arena_serve: ServeFactory, tmp_path: Path
) -> None:
    data = tmp_path / "data"
    data.mkdir()
    subs = {"data/": f"{data}/", "/tmp/learned.sqlite3": str(tmp_path / "learned.sqlite3")}
    db = data / "study.sqlite3"

    # 35: the study's server.
    argv = readme_argv(35, subs=subs)
    assert argv[3:] == ["serve", "--db", str(db)]
    s = arena_serve(*argv[4:], db=db)
    subs["127.0.0.1:8000"] = s.url.removeprefix("http://")

    # 36: participant P07's striker block against HAG. The study page creates this match; a
    # human-model subject plays the human seat in lockstep, as a person at the pad would.
    study = {"participant": "P07", "schedule": [{"role": "striker", "trials": STUDY_TRIALS}]}
    block = s.create(
        trials=STUDY_TRIALS, clock="lockstep", seed=5, label="study P07",
        striker={"kind": "human"}, keeper={"kind": "agent", "agent": "hag"}, study=study,
    )  # fmt: skip
    play_seat(s, block, "striker", "human-model:5")
    trials = s.wait_trials(block["id"], STUDY_TRIALS)
    goals = [t["index"] for t in trials if t["outcome"] == "goal"]
    misses = [t["index"] for t in trials if t["outcome"] != "goal"]
    assert goals and misses, [t["outcome"] for t in trials]
    # The pad's Y after a miss, and X after a goal: annotations override the outcome.
    for index, ok in ((misses[0], True), (goals[0], False)):
        r = httpx.patch(
            f"{s.url}/api/matches/{block['id']}/trials/{index}/annotation",
            json={"successful": ok}, timeout=10,
        )  # fmt: skip
        assert r.status_code == 200, r.text
    p07_successful = {t["index"]: t["outcome"] == "goal" for t in trials}
    p07_successful[misses[0]], p07_successful[goals[0]] = True, False
    listed = json.loads(run(readme_argv(36, subs=subs)).stdout)
    assert {(d["match_id"], d["participant"], d["role"]) for d in listed} == {
        (block["id"], "P07", "striker")
    }
    assert {d["trial"]: d["successful"] for d in listed} == p07_successful
    p07_kept = sum(p07_successful.values())

    # 37: a program plays a remote-agent striker seat; its trials serve as demonstrations too.
    created = json.loads(run(readme_argv(37, 0, subs=subs)).stdout)
    subs["m_XXXX"] = created["id"]
    agent_out = run(readme_argv(37, 1, subs=subs)).stdout
    feint = s.wait_trials(created["id"], FEINT_TRIALS)
    assert len(outcomes(agent_out)) == FEINT_TRIALS
    feint_goals = sum(t["outcome"] == "goal" for t in feint)

    # 38: learn from the server's file (while it runs) and from the server itself.
    learned, p07 = data / "learned.json.gz", data / "p07.json.gz"
    got = counts(run(readme_argv(38, 0, subs=subs)).stdout)
    total = STUDY_TRIALS + FEINT_TRIALS
    assert got["read"] == total and got["matches"] == 2
    assert got["kept"] == p07_kept + feint_goals
    assert got["dropped"] == got["unsuccessful"] == total - got["kept"]
    got = counts(run(readme_argv(38, 1, subs=subs)).stdout)
    assert got["read"] == total and got["kept"] == p07_kept
    assert got["striker seat of another kind"] == FEINT_TRIALS
    assert got["unsuccessful"] == STUDY_TRIALS - p07_kept
    from agents.bis.templates import load

    assert load(learned).demonstrations == p07_kept + feint_goals
    assert load(p07).demonstrations == p07_kept

    # 39: the learned BIS against HAG in-process; the results name the file and its digest.
    argv = readme_argv(39, subs=subs)
    played = json.loads(run(argv).stdout)
    assert played["templates"] == ref(learned)
    assert len(played["trials"]) == int(argv[argv.index("--trials") + 1])
    s.stop()

    # 40: the server again, with the template files; its BIS seats play from the first.
    argv = readme_argv(40, subs=subs)
    s = arena_serve(*argv[4:], db=db)
    subs["127.0.0.1:8000"] = s.url.removeprefix("http://")
    listing = s.get("/api/templates")
    assert [(t["name"], t["sha256"], t["default"]) for t in listing[:2]] == [
        (learned.name, ref(learned)["sha256"], True),
        (p07.name, ref(p07)["sha256"], False),
    ]
    assert listing[2]["name"] == "shipped"
    # A person in goal against the learned BIS (HAG's program in the human seat, lockstep):
    # the same outcomes as arena play with the same templates and seed.
    game = s.create(
        trials=3, clock="lockstep", seed=0,
        striker={"kind": "agent", "agent": "bis"}, keeper={"kind": "human"},
    )  # fmt: skip
    assert game["seats"]["striker"]["templates"] == ref(learned)
    play_seat(s, game, "keeper", "hag")
    records = s.wait_trials(game["id"], 3)
    assert all(r["templates"] == {"striker": ref(learned)} for r in records)
    argv = ["arena", "play", "--striker", "bis", "--keeper", "hag", "--trials", "3", "--seed", "0"]
    in_process = run(local_argv([*argv, "--templates", str(learned)])).stdout
    assert [(r["outcome"], f"{r['duration_s']:.2f}") for r in records] == outcomes(in_process)

    # The lobby: *Play goalkeeper* faces the default templates, *BIS templates* picks another.
    assert readme_emphasis(40) == ["Play goalkeeper", "BIS templates"]
    assert Path(CHROMIUM).exists(), "the browser tests need Debian's chromium"
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page()
        page.goto(s.url + "/")
        page.get_by_role("button", name="Play goalkeeper").click()
        page.wait_for_url("**/play.html?match=*")
        keeper_match = page.url.split("match=")[1].split("&")[0]
        page.goto(s.url + "/")
        page.wait_for_selector(f"#custom select[name=templates] option[value='{p07.name}']",
                               state="attached")  # fmt: skip
        page.wait_for_selector("#custom select[name=opponent] option[value=bis]", state="attached")
        page.select_option("#custom select[name=me]", "spectator")
        page.select_option("#custom select[name=opponent]", "bis")
        page.select_option("#custom select[name=templates]", p07.name)
        page.fill("#custom input[name=trials]", "1")
        page.click("#custom button[type=submit]")
        page.wait_for_url("**/play.html?match=*")
        watched = page.url.split("match=")[1].split("&")[0]
        browser.close()
    assert s.get(f"/api/matches/{keeper_match}")["seats"]["striker"]["templates"] == ref(learned)
    assert s.get(f"/api/matches/{watched}")["seats"]["striker"]["templates"] == ref(p07)
    for mid in (keeper_match, watched):
        s.end(mid)

    # 41: the learned BIS as a network client (same outcomes as in-process), and a tournament.
    seat = s.create(
        trials=3, clock="lockstep", seed=0,
        striker={"kind": "remote_agent", "agent": "bis"}, keeper={"kind": "agent", "agent": "hag"},
    )  # fmt: skip
    subs["m_XXXX"] = seat["id"]
    client = run(readme_argv(41, 0, subs=subs)).stdout
    assert f"(templates {learned.name} {ref(learned)['sha256']})" in client
    assert outcomes(client) == outcomes(in_process)
    argv = readme_argv(41, 1, subs=subs)
    tournament = json.loads(run(argv).stdout)
    assert tournament["templates"] == ref(learned)
    sets, per_set = (int(argv[argv.index(k) + 1]) for k in ("--sets", "--trials"))
    for p in tournament["pairings"]:
        assert [len(x["outcomes"]) for x in p["sets"]] == [per_set] * sets, p
    assert [(p["striker"], p["keeper"]) for p in tournament["pairings"]] == [
        ("bis", "hag"), ("bis", "strategic"),
    ]  # fmt: skip

    # 43: the README's learn command on the server's records as the server wrote them.
    stored = sum(len(s.get(f"/api/matches/{m['id']}/trials")) for m in s.get("/api/matches"))
    got = counts(run(readme_argv(43, subs={"data/arena.sqlite3": str(db)}), cwd=tmp_path).stdout)
    assert got["read"] == stored >= total + 6
    assert load(tmp_path / "mine.json.gz").demonstrations == got["kept"]
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    row = con.execute("SELECT templates_json FROM matches WHERE id = ?", (game["id"],)).fetchone()
    con.close()
    assert json.loads(row[0]) == {"striker": ref(learned)}
    # Once the match is no longer in memory, the API reads the same from the records.
    s.stop()
    s = arena_serve(db=db)
    assert s.get(f"/api/matches/{game['id']}")["seats"]["striker"]["templates"] == ref(learned)
    assert s.get(f"/api/matches/{game['id']}/trials")[0]["templates"] == {"striker": ref(learned)}


def _error_line(argv: list[str]) -> str:
    res = subprocess.run(local_argv(argv), cwd=REPO, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("arena: error: "), res.stderr
    return res.stderr


@pytest.mark.parametrize(
    "command",
    [
        ["play", "--striker", "bis"],
        [
            "agent",
            "--agent",
            "bis",
            "--role",
            "striker",
            "--url",
            "http://127.0.0.1:9/api/matches/m_x",
        ],
        ["serve", "--port", "0", "--no-exhibition"],
        ["tournament", "--striker", "bis", "--keeper", "hag", "--sets", "1", "--trials", "1"],
        ["report", "--quick", "--only", "bis-hag"],
    ],
    ids=lambda c: c[0],
)
def test_a_corrupt_or_wrong_template_file_is_one_line_and_status_2(
    command: list[str], tmp_path: Path
) -> None:
    corrupt = tmp_path / "cut.json.gz"
    corrupt.write_bytes(b"\x1f\x8b\x08\x00 not gzip")
    wrong = tmp_path / "trace.json"
    wrong.write_text(json.dumps({"columns": [], "rows": []}))
    db = [] if command[0] in ("play", "agent") else ["--db", str(tmp_path / "x.sqlite3")]
    for path, says in ((corrupt, "cannot read templates"), (wrong, "not a template file")):
        err = _error_line(["arena", *command, *db, "--templates", str(path)])
        assert str(path) in err and says in err


def test_learn_names_what_is_not_the_servers_records(tmp_path: Path) -> None:
    other = tmp_path / "other.sqlite3"
    sqlite3.connect(other).execute("CREATE TABLE trials (id INTEGER)").connection.commit()
    out = str(tmp_path / "t.json")
    err = _error_line(["arena", "learn", "--demos", str(other), "--out", out])
    assert "not the match server's records" in err and str(other) in err
    err = _error_line(["arena", "learn", "--demos", "http://127.0.0.1:9", "--out", out])
    assert "cannot reach the server" in err
    traces = tmp_path / "traces"
    traces.mkdir()
    err = _error_line(
        ["arena", "learn", "--demos", str(traces), "--participant", "P1", "--out", out]
    )
    assert "--participant" in err
    assert not Path(out).exists()


@pytest.mark.slow
def test_learn_filters_and_says_why_it_dropped_each_trial(
    arena_serve: ServeFactory, tmp_path: Path
) -> None:
    # The exhibition keeps results only: its trials have no trace to learn from.
    s = arena_serve("--exhibition-striker", "feint", exhibition=True)
    exhibition = s.get("/api/exhibition")["match_id"]
    s.wait_trials(exhibition, 1)
    a = s.create(
        trials=6, clock="lockstep", seed=1,
        striker={"kind": "agent", "agent": "feint"}, keeper={"kind": "agent", "agent": "hag"},
    )  # fmt: skip
    b = s.create(
        trials=4, clock="lockstep", seed=2,
        striker={"kind": "agent", "agent": "corner"}, keeper={"kind": "agent", "agent": "hag"},
    )  # fmt: skip
    by_match = {m["id"]: s.wait_trials(m["id"], m["trials"]) for m in (a, b)}
    s.end(exhibition)
    every = {m["id"]: s.get(f"/api/matches/{m['id']}/trials") for m in s.get("/api/matches")}
    read = sum(len(t) for t in every.values())
    out = str(tmp_path / "t.json")
    learn = ["arena", "learn", "--out", out]

    for source in (str(s.db), s.url):
        # --all --match: every trial of match a, whatever its outcome.
        got = counts(
            run(local_argv([*learn, "--demos", source, "--all", "--match", a["id"]])).stdout
        )
        assert got["read"] == read and got["kept"] == 6
        assert got["not the match asked for"] == read - 6
        # --seat-kind agent: the successful trials of both matches; the exhibition's lack traces.
        got = counts(run(local_argv([*learn, "--demos", source, "--seat-kind", "agent"])).stdout)
        goals = {mid: sum(t["outcome"] == "goal" for t in ts) for mid, ts in every.items()}
        kept = sum(goals[m["id"]] for m in (a, b))
        assert got["kept"] == kept, (got, by_match)
        assert got.get("no trace stored", 0) == goals[exhibition]
        assert got["unsuccessful"] == read - sum(goals.values())


def test_a_records_file_from_before_the_templates_column_gets_it(tmp_path: Path) -> None:
    from server.records import SCHEMA, Records

    old = SCHEMA.replace(",\n    templates_json TEXT", "")
    assert old != SCHEMA
    path = tmp_path / "old.sqlite3"
    con = sqlite3.connect(path)
    con.executescript(old)
    before = [r[1] for r in con.execute("PRAGMA table_info(matches)")]
    con.close()
    assert "templates_json" not in before
    records = Records(path)
    records.open()
    records.close()
    con = sqlite3.connect(path)
    columns = [r[1] for r in con.execute("PRAGMA table_info(matches)")]
    con.close()
    # Added by the migration, after the old file's columns (later columns may follow it).
    assert columns[: len(before)] == before and "templates_json" in columns[len(before) :]
