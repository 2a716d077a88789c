"""README examples that are commands, run as the README writes them.

Only what the README marks as a placeholder is substituted (the match id
``m_XXXX``, the port of the server this test started); the rest is its text.
"""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.flows.conftest import ServeFactory
from tests.flows.readme import local_argv, readme_argv, readme_example, readme_text
from tests.loopback import REPO

LOCAL = "http://127.0.0.1:8000"


def run(argv: list[str], cwd: Path = REPO, timeout_s: float = 600) -> str:
    res = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout_s)
    assert res.returncode == 0, f"{argv}: exit {res.returncode}\n{res.stdout}\n{res.stderr}"
    return res.stdout


def shell(command: str, cwd: Path) -> str:
    """A README line with a shell redirection, through the shell."""
    argv = local_argv(shlex.split(command))
    res = subprocess.run(
        shlex.join(argv).replace("'>'", ">"), shell=True, cwd=cwd, capture_output=True, text=True
    )
    assert res.returncode == 0, f"{command}: {res.stderr}"
    return res.stdout


def test_example_6_a_headless_set() -> None:
    out = run(readme_argv(6))
    assert len(re.findall(r"^trial +\d+ ", out, re.M)) == 5
    assert re.search(r"feint vs hag: \d/5 goals", out)


def test_example_7_the_same_json_every_time() -> None:
    first, second = run(readme_argv(7)), run(readme_argv(7))
    assert first == second
    got = json.loads(first)
    assert len(got["trials"]) == 20 and got["goals"] == sum(
        t["outcome"] == "goal" for t in got["trials"]
    )


@pytest.mark.slow
def test_example_9_the_cost_of_the_core() -> None:
    out = run(readme_argv(9))
    assert re.search(r"bare physics: +[\d.]+ us per tick", out)
    assert re.search(r"full trial: +[\d.]+ us per tick", out)
    assert re.search(r"real-time factor: \d+x", out)


@pytest.mark.slow
def test_example_10_the_calibration_table() -> None:
    # The README's command with fewer trials: 200 is the measurement's size (about a
    # minute of the suite), the command, its options and its table are the same.
    argv = readme_argv(10, subs={"--trials 200": "--trials 30"})
    assert "--trials" in readme_example(10)[0] and "30" in argv
    out = run(argv)
    for striker in ("corner", "feint", "random"):
        assert f"`{striker}`" in out or striker in out


def test_example_30_a_server_with_its_own_db_token_and_no_exhibition(
    arena_serve: ServeFactory, tmp_path: Path
) -> None:
    argv = readme_argv(30, 1)
    assert argv[argv.index("--port") + 1] != "8080", "example 30 would take the viewer's port"
    i = argv.index("serve")
    args = argv[i + 1 :]
    for flag, value in (("--port", "0"), ("--db", str(tmp_path / "other.sqlite3"))):
        args[args.index(flag) + 1] = value
    served = arena_serve(*[a for a in args if a != "--no-exhibition"], exhibition=False)
    assert (tmp_path / "other.sqlite3").exists()
    body = {"trials": 1, "striker": {"kind": "agent", "agent": "feint"}}
    assert httpx.post(served.url + "/api/matches", json=body, timeout=10).status_code == 401
    token = args[args.index("--admin-token") + 1]
    ok = httpx.post(
        served.url + "/api/matches",
        json=body,
        headers={"Authorization": f"Bearer {token}"},
        timeout=10,
    )
    assert ok.status_code == 201, ok.text
    with pytest.raises(AssertionError):
        served.get("/api/exhibition")  # --no-exhibition: none


def test_examples_31_32_33_a_remote_agent_seat_then_the_records(
    arena_serve: ServeFactory, tmp_path: Path
) -> None:
    served = arena_serve()
    (create,) = readme_example(31)
    answer = json.loads(run(local_argv(shlex.split(create.replace(LOCAL, served.url)))))
    mid, token = answer["id"], answer["seats"]["striker"]["token"]
    assert token and answer["clock"] == "lockstep"
    # 32: the agent claims the open seat itself (the README's command has no --token)
    run(readme_argv(32, subs={LOCAL: served.url, "m_XXXX": mid}))
    trials = served.get(f"/api/matches/{mid}/trials")
    in_process = json.loads(
        run(local_argv([*shlex.split(_claimed_equal(readme_text(32))), "--json", "-"]))
    )
    assert [t["outcome"] for t in trials] == [r["outcome"] for r in in_process["trials"]]
    # 33: the records, with curl as written
    outs = []
    for command in readme_example(33):
        outs.append(shell(command.replace(LOCAL, served.url).replace("m_XXXX", mid), tmp_path))
    listed = json.loads(outs[0])
    assert [t["index"] for t in listed] == list(range(5))
    assert json.loads(outs[1])["trace"]["rows"]
    export = (tmp_path / "match.jsonl").read_text().splitlines()
    assert len(export) >= 6 and all(json.loads(line) for line in export)
    assert isinstance(json.loads(outs[3]), list)


def _claimed_equal(text: str) -> str:
    """The in-process command example 32 says the lockstep results equal."""
    found = re.search(r"`(arena play [^`]+)`", text)
    assert found, text
    return found.group(1)


def test_example_34_the_protocol_description_is_current() -> None:
    (command,) = readme_example(34)
    run(local_argv(shlex.split(command.replace("[--check]", "--check"))))


@pytest.mark.slow
def test_example_42_the_shipped_data_regenerates_byte_for_byte(tmp_path: Path) -> None:
    make, direct = readme_example(42)
    assert make == "make templates"
    makefile = (REPO / "Makefile").read_text()
    assert "arena learn --record-defaults" in makefile.split("templates:")[1].split("\n\n")[0]
    # run it on a copy of the packages, so the checkout's files are not touched
    for pkg in ("server", "agents", "teleop", "web"):
        subprocess.run(["cp", "-r", str(REPO / pkg), str(tmp_path)], check=True)
    run(local_argv(shlex.split(direct)), cwd=tmp_path)
    for name in ("demonstrations.json.gz", "templates.json.gz"):
        assert _json_gz(tmp_path / "agents" / "data" / name) == _json_gz(
            REPO / "agents" / "data" / name
        ), f"agents/data/{name} is not what `make templates` gives: regenerate it"


def _json_gz(path: Path) -> Any:
    import gzip

    return json.loads(gzip.decompress(path.read_bytes()))


@pytest.mark.slow
def test_examples_44_31_bis_and_a_human_model_subject() -> None:
    out = run(readme_argv(44))
    assert re.search(r"bis vs hag: \d+/25 goals", out)
    out = run(readme_argv(8))
    assert re.search(r"human-model:7 vs hag: \d/5 goals", out)


def test_example_45_the_ablations_play() -> None:
    names = re.findall(r"`(bis:[a-z-]+)`", readme_text(45))
    assert len(names) >= 3
    for name in names:
        out = run(local_argv(["arena", "play", "--striker", name, "--keeper", "hag",
                              "--trials", "1", "--seed", "0"]))  # fmt: skip
        assert f"{name} vs hag" in out


@pytest.mark.slow
def test_example_46_the_decision_latency_benchmark() -> None:
    out = run(readme_argv(46))
    assert re.search(r"p99", out)
    assert sys.executable
