"""MCAP export of a match played on a real ``arena serve``: the CLI and the REST route."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from mcap.reader import make_reader

from server.mcap_export import ROW_TOPICS, TOPICS
from tests.loopback import REPO, start_serve_process


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    tmp = tmp_path_factory.mktemp("mcap")
    db = tmp / "arena.sqlite3"
    proc, url = start_serve_process(db, tmp / "serve.log")
    try:
        yield url, db
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def ended_match(url: str, body: dict[str, Any]) -> str:
    r = httpx.post(f"{url}/api/matches", json=body, timeout=30)
    assert r.status_code == 201, r.text
    match_id: str = r.json()["id"]
    deadline = time.monotonic() + 120
    while httpx.get(f"{url}/api/matches/{match_id}", timeout=10).json()["status"] != "ended":
        assert time.monotonic() < deadline, "the match did not end"
        time.sleep(0.1)
    return match_id


def read_mcap(data: bytes) -> tuple[dict[str, list[dict[str, Any]]], dict[str, str], list[Any]]:
    import io

    reader = make_reader(io.BytesIO(data))
    by_topic: dict[str, list[dict[str, Any]]] = {t: [] for t in TOPICS}
    times = []
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        assert schema is not None and schema.encoding == "jsonschema"
        assert channel.message_encoding == "json"
        assert json.loads(schema.data)["title"] == schema.name
        by_topic[channel.topic].append(json.loads(message.data))
        times.append((channel.topic, message.log_time))
    meta = {m.name: m.metadata for m in reader.iter_metadata()}
    return by_topic, meta["match"], times


def test_export_matches_the_traces(served: tuple[str, Path], tmp_path: Path) -> None:
    url, db = served
    match_id = ended_match(
        url,
        {
            "trials": 2,
            "clock": "lockstep",
            "seed": 3,
            "striker": {"kind": "agent", "agent": "bis"},  # annotates every tick
            "keeper": {"kind": "agent", "agent": "hag"},
        },
    )
    traces = [
        httpx.get(f"{url}/api/matches/{match_id}/trials/{i}/trace", timeout=30).json()
        for i in range(2)
    ]
    out = tmp_path / "match.mcap"
    command = ["export", match_id, "--mcap", str(out), "--db", str(db)]
    done = subprocess.run(
        [sys.executable, "-m", "arena_cli.main", *command], cwd=REPO, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert "2 trials" in done.stderr
    served_bytes = httpx.get(f"{url}/api/matches/{match_id}/export.mcap", timeout=60)
    assert served_bytes.status_code == 200
    assert served_bytes.content == out.read_bytes()  # the route and the command: one file

    by_topic, meta, _ = read_mcap(out.read_bytes())
    assert meta["id"] == match_id and meta["striker_agent"] == "bis"
    assert "participant" not in meta
    rows = [r for t in traces for r in t["trace"]["rows"]]
    cols = traces[0]["trace"]["columns"]
    for topic in ROW_TOPICS:
        assert len(by_topic[topic]) == len(rows), topic
    events = sum(len(t["trace"]["events"]) for t in traces)
    assert len(by_topic["/events"]) == events
    notes = Counter(n["role"] for t in traces for n in t["trace"]["annotations"])
    assert notes["striker"] > 0
    assert len(by_topic["/striker/annotation"]) == notes["striker"]
    assert len(by_topic["/keeper/annotation"]) == notes["keeper"]
    assert [m["outcome"] for m in by_topic["/trials"]] == [t["result"]["outcome"] for t in traces]

    for role in ("striker", "keeper"):
        poses = by_topic[f"/{role}/pose"]
        for msg, row in ((poses[0], rows[0]), (poses[-1], rows[-1])):
            want = [row[cols.index(f"{role}_{c}")] for c in ("x", "y", "theta")]
            assert [msg["x"], msg["y"], msg["theta"]] == want
    for role in ("striker", "keeper"):  # the same poses in Foxglove's schema, for its 3D panel
        for mine, foxglove in zip(
            by_topic[f"/{role}/pose"], by_topic[f"/foxglove/{role}"], strict=True
        ):
            p = foxglove["pose"]
            assert (p["position"]["x"], p["position"]["y"]) == (mine["x"], mine["y"])
            q = p["orientation"]
            assert math.atan2(q["z"], q["w"]) * 2 == pytest.approx(mine["theta"], abs=1e-9)
            assert foxglove["frame_id"] == "field"
    last = by_topic["/striker/action"][-1]
    assert last["kick"] == bool(rows[-1][cols.index("striker_action_kick")])


def test_time_is_simulated_and_trials_follow_each_other(
    served: tuple[str, Path], tmp_path: Path
) -> None:
    url, _ = served
    match_id = ended_match(
        url,
        {
            "trials": 2,
            "clock": "lockstep",
            "seed": 1,
            "striker": {"kind": "agent", "agent": "feint"},
            "keeper": {"kind": "agent", "agent": "hag"},
        },
    )
    data = httpx.get(f"{url}/api/matches/{match_id}/export.mcap", timeout=60).content
    by_topic, _, times = read_mcap(data)
    poses = by_topic["/ball"]
    first_of_second = next(i for i, m in enumerate(poses) if m["trial"] == 1)
    pose_times = [ns for topic, ns in times if topic == "/ball"]
    assert pose_times[0] == 0
    assert pose_times[1] == 20_000_000  # one control tick, 0.02 s, in nanoseconds
    duration = by_topic["/trials"][0]["duration_s"]
    assert pose_times[first_of_second] == round((duration + 1.0) * 1e9)  # a 1 s gap


def test_bad_exports_are_refused(served: tuple[str, Path], tmp_path: Path) -> None:
    url, db = served
    r = httpx.get(f"{url}/api/matches/m_000000000000/export.mcap", timeout=10)
    assert r.status_code == 404
    run = [sys.executable, "-m", "arena_cli.main", "export"]
    done = subprocess.run(
        [*run, "m_000000000000", "--mcap", str(tmp_path / "x.mcap"), "--db", str(db)],
        cwd=REPO, capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip() == "arena: error: no match 'm_000000000000' in the records"
    assert not (tmp_path / "x.mcap").exists()
    missing = tmp_path / "none.sqlite3"
    done = subprocess.run(
        [*run, "m_1", "--mcap", str(tmp_path / "x.mcap"), "--db", str(missing)],
        cwd=REPO, capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 2 and "no records at" in done.stderr
    assert not missing.exists()  # the export never creates a database
