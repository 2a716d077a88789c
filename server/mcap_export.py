"""A recorded match as one MCAP file, for Foxglove and the other robotics log tools.

``write_match(out, conn, match_id)`` reads the server's SQLite records (the
match, its trials' traces and events) and writes an MCAP file: a channel per
topic of docs/mcap.md, every message JSON with a JSON Schema, so Foxglove's
Plot, Raw Messages and State Transitions panels read them without a plug-in.
Log and publish times are simulated time in nanoseconds: trial i starts where
trial i-1 ended plus ``TRIAL_GAP_S``, so the trials of a match follow each other
on one time axis; every message of ours also carries its ``trial``, ``tick`` and
``t`` (seconds since the trial's start). The ``/foxglove/*`` topics repeat the true
poses in Foxglove's own ``foxglove.PoseInFrame`` schema, for its 3D panel.
"""

from __future__ import annotations

import json
import math
import sqlite3
from typing import IO, Any

from mcap.writer import Writer

from arena_core.packed_trace import unpack_trace

TRIAL_GAP_S = 1.0
MATCH_METADATA = (
    *("id", "created_at", "label", "clock", "trials", "seed"),
    *("striker_kind", "striker_agent", "keeper_kind", "keeper_agent", "trial_config_json"),
)
LIBRARY = "shaping-arena"


class ExportError(Exception):
    """The match cannot be exported (unknown, or no trial with a trace)."""


def _stamp() -> dict[str, Any]:
    return {
        "trial": {"type": "integer", "description": "trial index in the match"},
        "tick": {"type": "integer", "description": "control tick in the trial"},
        "t": {"type": "number", "description": "simulated seconds since the trial's start"},
    }


def _schema(title: str, description: str, fields: dict[str, Any]) -> dict[str, Any]:
    props = {**_stamp(), **fields}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
        "required": list(props),
    }


NUM = {"type": "number"}
POSE = {"x": NUM, "y": NUM, "theta": NUM}
OBS_FIELDS = (
    *("own_x", "own_y", "own_theta", "opp_x", "opp_y", "opp_theta"),
    *("ball_x", "ball_y", "ball_vx", "ball_vy"),
)
SCHEMAS: dict[str, dict[str, Any]] = {
    "arena.Pose2D": _schema("arena.Pose2D", "true pose, field frame (m, rad)", POSE),
    "arena.Ball": _schema(
        "arena.Ball",
        "true ball position and velocity (m, m/s)",
        {"x": NUM, "y": NUM, "vx": NUM, "vy": NUM},
    ),
    "arena.Action": _schema(
        "arena.Action",
        "the action applied at this tick: [-1, 1] fractions of the maximum speeds",
        {
            "dx": NUM,
            "dy": NUM,
            "dtheta": NUM,
            "kick": {"type": "boolean"},
            "dive": {"type": "integer", "enum": [-1, 0, 1]},
        },
    ),
    "arena.Observation": _schema(
        "arena.Observation",
        "what the robot sensed at this tick (noisy, the opponent delayed)",
        dict.fromkeys(OBS_FIELDS, NUM),
    ),
    "arena.DStar": _schema(
        "arena.DStar",
        "the keeper's distance from the optimal blocking point (m), null when undefined",
        {"d_star": {"type": ["number", "null"]}},
    ),
    "arena.Event": _schema(
        "arena.Event",
        "a referee event: kick, dive, touches, outcome",
        {"kind": {"type": "string"}, "detail": {"type": "object"}},
    ),
    "arena.Annotation": _schema(
        "arena.Annotation",
        "an agent's annotation at this tick (the BIS striker's beliefs and plan)",
        {"data": {"type": "object"}},
    ),
    "arena.TrialResult": _schema(
        "arena.TrialResult",
        "a trial's result, at its end",
        {
            "seed": {"type": "integer"},
            "outcome": {"type": "string"},
            "duration_s": NUM,
            "kick_time_s": {"type": ["number", "null"]},
            "final_d_star_m": {"type": ["number", "null"]},
        },
    ),
}
# Foxglove's own pose schema (its well-known name, JSON-encoded), so the 3D panel draws
# both robots and the ball in the frame "field" with no plug-in.
_VEC3 = {"type": "object", "properties": dict.fromkeys("xyz", NUM)}
SCHEMAS["foxglove.PoseInFrame"] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "foxglove.PoseInFrame",
    "description": "a pose in a frame (Foxglove's schema): the field frame, z up",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "frame_id": {"type": "string"},
        "pose": {
            "type": "object",
            "properties": {
                "position": _VEC3,
                "orientation": {"type": "object", "properties": dict.fromkeys("xyzw", NUM)},
            },
        },
    },
}
FRAME_ID = "field"
TOPICS: dict[str, str] = {  # topic -> schema
    "/striker/pose": "arena.Pose2D",
    "/keeper/pose": "arena.Pose2D",
    "/ball": "arena.Ball",
    "/striker/action": "arena.Action",
    "/keeper/action": "arena.Action",
    "/striker/observation": "arena.Observation",
    "/keeper/observation": "arena.Observation",
    "/d_star": "arena.DStar",
    "/events": "arena.Event",
    "/striker/annotation": "arena.Annotation",
    "/keeper/annotation": "arena.Annotation",
    "/trials": "arena.TrialResult",
    "/foxglove/striker": "foxglove.PoseInFrame",
    "/foxglove/keeper": "foxglove.PoseInFrame",
    "/foxglove/ball": "foxglove.PoseInFrame",
}
# Topics with one message per trace row (tick); the others follow events and annotations.
_NOT_PER_ROW = ("arena.Event", "arena.Annotation", "arena.TrialResult")
ROW_TOPICS = tuple(t for t, schema in TOPICS.items() if schema not in _NOT_PER_ROW)


def _ns(seconds: float) -> int:
    return round(seconds * 1e9)


class _Out:
    def __init__(self, out: IO[bytes]) -> None:
        self.w = Writer(out)
        self.w.start(profile="", library=LIBRARY)
        schema_ids = {
            name: self.w.register_schema(name, "jsonschema", json.dumps(s).encode())
            for name, s in SCHEMAS.items()
        }
        self.channels = {
            topic: self.w.register_channel(topic, "json", schema_ids[schema])
            for topic, schema in TOPICS.items()
        }
        self.counts = dict.fromkeys(TOPICS, 0)

    def put(self, topic: str, at_s: float, msg: dict[str, Any]) -> None:
        ns = _ns(at_s)
        seq = self.counts[topic]
        self.counts[topic] = seq + 1
        data = json.dumps(msg, separators=(",", ":")).encode()
        self.w.add_message(
            self.channels[topic], log_time=ns, data=data, publish_time=ns, sequence=seq
        )


def _pose_in_frame(
    when: dict[str, int], x: float, y: float, z: float, theta: float
) -> dict[str, Any]:
    half = 0.5 * theta
    return {
        "timestamp": when,
        "frame_id": FRAME_ID,
        "pose": {
            "position": {"x": x, "y": y, "z": z},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)},
        },
    }


def _trial_messages(out: _Out, index: int, start_s: float, trace: dict[str, Any]) -> None:
    """The messages of one trial's trace, its time axis starting at ``start_s``."""
    col = {c: i for i, c in enumerate(trace["columns"])}
    rows: list[list[Any]] = trace["rows"]
    put = out.put
    it, ib, kx = col["t"], col["ball_x"], col["keeper_x"]
    ball_z = 0.0325  # the ball's radius: it rolls on the carpet
    roles = []
    for role in ("striker", "keeper"):
        pose = [col[f"{role}_{c}"] for c in ("x", "y", "theta")]
        act = [col[f"{role}_action_{c}"] for c in ("dx", "dy", "dtheta", "kick", "dive")]
        obs = [(f, col[f"{role}_obs_{f}"]) for f in OBS_FIELDS]
        roles.append((f"/{role}/pose", f"/{role}/action", f"/{role}/observation", pose, act, obs))
    for row in rows:
        t = float(row[it])
        at = start_s + t
        stamp = {"trial": index, "tick": int(row[col["tick"]]), "t": t}
        for pose_topic, act_topic, obs_topic, pose, act, obs in roles:
            x, y, theta = (row[i] for i in pose)
            put(pose_topic, at, {**stamp, "x": x, "y": y, "theta": theta})
            dx, dy, dtheta, kick, dive = (row[i] for i in act)
            action = {"dx": dx, "dy": dy, "dtheta": dtheta, "kick": bool(kick), "dive": int(dive)}
            put(act_topic, at, {**stamp, **action})
            put(obs_topic, at, {**stamp, **{f: row[i] for f, i in obs}})
        bx, by, bvx, bvy = row[ib : ib + 4]
        put("/ball", at, {**stamp, "x": bx, "y": by, "vx": bvx, "vy": bvy})
        ns = _ns(at)
        when = {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}
        for topic, i in (("/foxglove/striker", col["striker_x"]), ("/foxglove/keeper", kx)):
            put(topic, at, _pose_in_frame(when, row[i], row[i + 1], 0.0, row[i + 2]))
        put("/foxglove/ball", at, _pose_in_frame(when, bx, by, ball_z, 0.0))
        put("/d_star", at, {**stamp, "d_star": row[col["d_star"]]})
    dt = float(rows[1][it] - rows[0][it]) if len(rows) > 1 else 0.02
    for ev in trace["events"]:
        t = float(ev["t"])
        stamp = {"trial": index, "tick": int(ev["tick"]), "t": t}
        put("/events", start_s + t, {**stamp, "kind": ev["kind"], "detail": ev["detail"]})
    for note in trace["annotations"]:
        tick = int(note["tick"])
        t = float(rows[tick][it]) if tick < len(rows) else tick * dt
        stamp = {"trial": index, "tick": tick, "t": t}
        put(f"/{note['role']}/annotation", start_s + t, {**stamp, "data": note["data"]})


def write_match(out: IO[bytes], conn: sqlite3.Connection, match_id: str) -> dict[str, int]:
    """Write match ``match_id`` of the records behind ``conn``; returns messages per topic."""
    conn.row_factory = sqlite3.Row  # (the server's reading connections have it already)
    match = conn.execute("SELECT * FROM matches WHERE id = ?", (match_id,)).fetchone()
    if match is None:
        raise ExportError(f"no match {match_id!r} in the records")
    trials = conn.execute(
        "SELECT * FROM trials WHERE match_id = ? ORDER BY idx", (match_id,)
    ).fetchall()
    if not any(t["trace_gz"] is not None for t in trials):
        why = "no recorded trial" if not trials else "results only, no traces (an exhibition)"
        raise ExportError(f"match {match_id!r} has {why}: nothing to export")
    w = _Out(out)
    # What the match was, never who played it (a study's participant stays in the records).
    meta = {k: str(match[k]) for k in MATCH_METADATA if match[k] is not None}
    w.w.add_metadata("match", meta)
    start = 0.0
    for t in trials:
        index = int(t["idx"])
        end = start + float(t["duration_s"])
        if t["trace_gz"] is not None:
            _trial_messages(w, index, start, unpack_trace(t["trace_gz"]))
        result = {
            "trial": index,
            "tick": int(t["ticks"]),
            "t": float(t["duration_s"]),
            "seed": int(t["seed"]),
            "outcome": t["outcome"],
            "duration_s": float(t["duration_s"]),
            "kick_time_s": t["kick_time_s"],
            "final_d_star_m": t["final_d_star_m"],
        }
        w.put("/trials", end, result)
        start = end + TRIAL_GAP_S
    w.w.finish()
    return w.counts
