"""MCAP export of a match played on a real ``arena serve``: the CLI and the REST route."""

from __future__ import annotations

import itertools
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

from agents.base import Agent
from agents.registry import make_agent
from arena_core.rollout import iter_set
from arena_core.types import Action, Observation
from server.mcap_export import ROW_TOPICS, TOPICS, flag_ticks
from tests.loopback import REPO, start_serve_process

STAMP = ("trial", "tick", "t")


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
    """Messages by topic, the match's metadata, (topic, log time) in the file's order; and
    checks the file is in time order: its messages, and its chunks one after another."""
    import io

    reader = make_reader(io.BytesIO(data))
    summary = reader.get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    for a, b in itertools.pairwise(chunks):
        assert a.message_end_time <= b.message_start_time  # chunks never overlap in time
    by_topic: dict[str, list[dict[str, Any]]] = {t: [] for t in TOPICS}
    times = []
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        assert schema is not None and schema.encoding == "jsonschema"
        assert channel.message_encoding == "json"
        assert json.loads(schema.data)["title"] == schema.name
        by_topic[channel.topic].append(json.loads(message.data))
        times.append((channel.topic, message.log_time))
    meta = {m.name: m.metadata for m in reader.iter_metadata()}
    stamps = [ns for _, ns in times]
    assert stamps == sorted(stamps)  # written in time order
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
    for role, flag in (("striker", "kick"), ("keeper", "dive")):  # the env's action vector
        commands = [m["command"] for m in by_topic[f"/{role}/action"]]
        assert commands == [float(r[cols.index(f"{role}_action_{flag}")]) for r in rows]
        assert set(by_topic[f"/{role}/action"][0]) == {*STAMP, "dx", "dy", "dtheta", "command"}
    assert 1.0 in [m["command"] for m in by_topic["/striker/action"]]  # BIS kicked
    # the flags of the observation: after the tick of the ball's strike and of the dive
    for i, trace in enumerate(traces):
        struck, dived = flag_ticks(trace["trace"]["events"])
        assert struck < math.inf
        for role in ("striker", "keeper"):
            msgs = [m for m in by_topic[f"/{role}/observation"] if m["trial"] == i]
            assert [m["kicked"] for m in msgs] == [m["tick"] > struck for m in msgs]
            want = [role == "striker" and m["tick"] > dived for m in msgs]
            assert [m["opponent_dived"] for m in msgs] == want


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


class Watching(Agent):
    """An agent that notes the flags of every observation it is given."""

    def __init__(self, inner: Agent) -> None:
        super().__init__()
        self.inner, self.roles, self.seen = inner, inner.roles, []

    def reset(self, geometry: Any, role: Any, seed: int) -> None:
        super().reset(geometry, role, seed)
        self.inner.reset(geometry, role, seed)

    def start_trial(self, index: int) -> None:
        self.inner.start_trial(index)

    def end_trial(self, outcome: Any) -> None:
        self.inner.end_trial(outcome)

    def act(self, obs: Observation) -> Action:
        self.seen.append((obs.kicked, obs.opponent_dived))
        return self.inner.act(obs)


def test_the_observation_flags_from_the_events_are_the_cores() -> None:
    """Against the core's own observations: flag_ticks reads them back from a trace."""
    for seed in (1, 4):
        striker, keeper = Watching(make_agent("feint")), Watching(make_agent("hag"))
        (played,) = iter_set(striker, keeper, 1, seed)
        trace = played.trace.to_json()
        struck, dived = flag_ticks(trace["events"])  # type: ignore[arg-type]
        ticks = [int(r[0]) for r in trace["rows"]]  # type: ignore[attr-defined]
        assert struck < math.inf and dived < math.inf  # both flags flip in these trials
        assert striker.seen == [(k > struck, k > dived) for k in ticks]
        assert keeper.seen == [(k > struck, False) for k in ticks]
