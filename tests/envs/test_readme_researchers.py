"""README examples 55-61 ("For learning researchers"), run from the README's own text.

The CEM example (41) runs with small arguments appended to the README's command
(argparse keeps the last value), so its flow (train, save, tournament, server)
is the README's, in seconds; its weights then play examples 57-59.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from mcap.reader import make_reader

from tests.flows.readme import README, readme_argv, readme_example
from tests.loopback import REPO, start_serve_process

SMALL = ["--iterations", "2", "--population", "4", "--elite", "2", "--trials", "2",
         "--eval-trials", "2", "--play-sets", "1", "--play-trials", "2"]  # fmt: skip


def run(argv: list[str], env: dict[str, str] | None = None, cwd: Path = REPO) -> str:
    done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=280)
    assert done.returncode == 0, f"{argv}: {done.stderr[-2000:]}"
    return done.stdout


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("cem") / "cem_keeper.json"
    text = run([*readme_argv(56), *SMALL, "--out", str(out)])
    return out, text


@pytest.fixture(scope="module")
def policy_env(trained: tuple[Path, str]) -> dict[str, str]:
    return {**os.environ, "CEM_KEEPER": str(trained[0])}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    # data/arena.sqlite3 under a scratch folder: example 60's `arena export` reads its default
    tmp = tmp_path_factory.mktemp("served")
    (tmp / "data").mkdir()
    proc, url = start_serve_process(tmp / "data" / "arena.sqlite3", tmp / "serve.log")
    try:
        yield url, tmp
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_40_the_checkers() -> None:
    out = run(readme_argv(55))
    assert out.count("ok   ") == 4 and "FAIL" not in out


def test_41_the_cem_example(trained: tuple[Path, str]) -> None:
    out, text = trained
    assert len(re.findall(r"^iteration +\d+ ", text, re.M)) == 2
    saved = json.loads(out.read_text())
    assert len(saved["weights"]) == 2 and len(saved["weights"][0]) == 5
    assert [c["iteration"] for c in saved["curve"]] == [0, 1]
    assert "tournament: feint vs examples/cem_keeper.py:policy: striker success" in text
    assert "tournament: feint vs hag: striker success" in text
    assert re.search(r"server: .*/api/matches/m_\w+: the policy kept out \d of 2 in lockstep", text)


def test_42_to_44_in_process_tournament_network(
    policy_env: dict[str, str], server: tuple[str, Path], tmp_path: Path
) -> None:
    played = json.loads(run([*readme_argv(57), "--json", "-"], policy_env))
    in_process = [(t["outcome"], t["duration_s"]) for t in played["trials"]]
    assert len(in_process) == 10

    db = tmp_path / "cem.sqlite3"
    argv = readme_argv(58, subs={"/tmp/cem.sqlite3": str(db)})
    tour = json.loads(run([*argv, "--json", "-", "--no-progress"], policy_env))
    assert [p["keeper"] for p in tour["pairings"]] == ["examples/cem_keeper.py:policy", "hag"]

    url, _ = server
    port = {"http://127.0.0.1:8000": url}
    created = json.loads(run(readme_argv(59, 0, port)))
    match_id = created["id"]
    got = json.loads(
        run([*readme_argv(59, 1, {**port, "m_XXXX": match_id}), "--json", "-"], policy_env)
    )
    assert [(t["outcome"], t["duration_s"]) for t in got["trials"]] == in_process


def test_45_mcap_export(server: tuple[str, Path], tmp_path: Path) -> None:
    url, folder = server
    r = httpx.post(
        f"{url}/api/matches",
        json={"trials": 1, "clock": "lockstep", "seed": 2,
              "striker": {"kind": "agent", "agent": "feint"},
              "keeper": {"kind": "agent", "agent": "hag"}},
        timeout=30,
    )  # fmt: skip
    match_id = r.json()["id"]
    deadline = time.monotonic() + 60
    while httpx.get(f"{url}/api/matches/{match_id}", timeout=10).json()["status"] != "ended":
        assert time.monotonic() < deadline, "the match did not end"
        time.sleep(0.05)
    subs = {"m_XXXX": match_id, "http://127.0.0.1:8000": url}
    exported = readme_argv(60, 0, subs)
    run(exported, cwd=folder)  # reads ./data/arena.sqlite3, the default --db
    file_bytes = (folder / "match.mcap").read_bytes()
    (folder / "match.mcap").unlink()
    run(readme_argv(60, 1, subs), cwd=folder)
    assert (folder / "match.mcap").read_bytes() == file_bytes
    with (folder / "match.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    topics = {c.id: c.topic for c in summary.channels.values()}
    counts = {topics[i]: n for i, n in summary.statistics.channel_message_counts.items()}
    assert counts["/trials"] == 1 and counts["/ball"] == counts["/keeper/pose"] > 100


def test_46_the_benchmark_prints_its_figures() -> None:
    argv = [*readme_argv(61), "--trials", "2", "--repeat", "1", "--vector-steps", "100"]
    out = run([*argv, "--rounds", "1"])
    assert re.search(r"ratio env / full trial: \d+\.\d\d", out)
    # per ticks_per_step (1 and 10): the bare processes' two ideals, then the four vector
    # setups
    assert len(re.findall(r"no pipes \(the ideal\).*ratio \d+\.\d\d", out)) == 2
    assert len(re.findall(r"synchronous vector env's ideal.*ratio \d+\.\d\d", out)) == 2
    assert len(re.findall(r"ratio \d+\.\d\d \(target 1\.7; ", out)) == 8
    assert len(re.findall(r"CPU per vector step: main \d+ us", out)) == 8
    assert len(re.findall(r"async_vector_env\(fast_step=False\): 1:", out)) == 2


def test_the_python_snippet_runs() -> None:
    text = README.read_text()
    section = text[text.index("**Learning research**") :]  # the README's flow for researchers
    snippet = section[section.index("```python\n") + 10 : section.index("```\n", 10)]
    out = run([sys.executable, "-c", snippet])
    outcome, reward = out.split()
    assert outcome in ("goal", "saved", "missed") and float(reward) in (-1.0, 1.0)
    assert readme_example(56)  # docs/examples.md's researchers' section goes on from 55
