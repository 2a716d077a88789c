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

A trial's messages are written in time order (rows, events and annotations merged;
at one time, the row's first), so the chunks of the file follow each other in time
and never overlap. An action is the environments' action vector
(``agents/policy.py``: dx, dy, dtheta, command), the command being the one that
gives the applied action: 1 or 0 for the striker's kick, +1, 0 or -1 for the
keeper's dive (the traces store the applied action, not a policy's value before
its threshold). An observation has the 13 numbers of the environments'
observation vector but t: its ``kicked`` and ``opponent_dived`` flags are read
from the trace's events, as the core sets them (the ball struck, the keeper's dive
commanded, at a tick before the row's).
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
BOOL = {"type": "boolean"}
POSE = {"x": NUM, "y": NUM, "theta": NUM}
OBS_FIELDS = (
    *("own_x", "own_y", "own_theta", "opp_x", "opp_y", "opp_theta"),
    *("ball_x", "ball_y", "ball_vx", "ball_vy"),
)
OBS_FLAGS = ("kicked", "opponent_dived")
SCHEMAS: dict[str, dict[str, Any]] = {
    "arena.Pose2D": _schema("arena.Pose2D", "true pose, field frame (m, rad)", POSE),
    "arena.Ball": _schema(
        "arena.Ball",
        "true ball position and velocity (m, m/s)",
        {"x": NUM, "y": NUM, "vx": NUM, "vy": NUM},
    ),
    "arena.Action": _schema(
        "arena.Action",
        "the action applied at this tick as the environments' action vector: dx, dy, "
        "dtheta in [-1, 1] (fractions of the maximum speeds), command (the striker: 1 "
        "kick pressed, 0 not; the keeper: +1 dive to its left, -1 to its right, 0 none)",
        {"dx": NUM, "dy": NUM, "dtheta": NUM, "command": NUM},
    ),
    "arena.Observation": _schema(
        "arena.Observation",
        "what the robot sensed at this tick (noisy, the opponent delayed); kicked: the "
        "ball struck; opponent_dived: the keeper's dive (the striker's observation only)",
        {**dict.fromkeys(OBS_FIELDS, NUM), **dict.fromkeys(OBS_FLAGS, BOOL)},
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
        self._queue: list[tuple[int, str, dict[str, Any]]] = []

    def put(self, topic: str, at_s: float, msg: dict[str, Any]) -> None:
        """Queue a message; ``flush`` writes the queue in time order."""
        self._queue.append((_ns(at_s), topic, msg))

    def flush(self) -> None:
        self._queue.sort(key=lambda m: m[0])  # stable: at one time, in the order put
        for ns, topic, msg in self._queue:
            seq = self.counts[topic]
            self.counts[topic] = seq + 1
            data = json.dumps(msg, separators=(",", ":")).encode()
            self.w.add_message(
                self.channels[topic], log_time=ns, data=data, publish_time=ns, sequence=seq
            )
        self._queue.clear()


def flag_ticks(events: list[dict[str, Any]]) -> tuple[float, float]:
    """The ticks of a trial's ball strike and dive (inf if none): an observation at row
    tick k has ``kicked`` when k is after the first, the striker's ``opponent_dived``
    when after the second (``arena_core.trial``: events carry the tick they happen in)."""
    first = {"ball_struck": math.inf, "dive": math.inf}
    for ev in events:
        kind = ev["kind"]
        if kind in first and first[kind] == math.inf:
            first[kind] = int(ev["tick"])
    return first["ball_struck"], first["dive"]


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
    struck, dived = flag_ticks(trace["events"])
    roles = []
    for role in ("striker", "keeper"):
        pose = [col[f"{role}_{c}"] for c in ("x", "y", "theta")]
        act = [col[f"{role}_action_{c}"] for c in ("dx", "dy", "dtheta", "kick", "dive")]
        obs = [(f, col[f"{role}_obs_{f}"]) for f in OBS_FIELDS]
        # the keeper's observation never has its opponent dived (the striker does not dive)
        dive_tick = dived if role == "striker" else math.inf
        is_striker = role == "striker"
        roles.append(
            (f"/{role}/pose", f"/{role}/action", f"/{role}/observation", pose, act, obs,
             dive_tick, is_striker)
        )  # fmt: skip
    for row in rows:
        t = float(row[it])
        at = start_s + t
        tick = int(row[col["tick"]])
        stamp = {"trial": index, "tick": tick, "t": t}
        kicked = tick > struck
        for pose_topic, act_topic, obs_topic, pose, act, obs, dive_tick, is_striker in roles:
            x, y, theta = (row[i] for i in pose)
            put(pose_topic, at, {**stamp, "x": x, "y": y, "theta": theta})
            dx, dy, dtheta, kick, dive = (row[i] for i in act)
            command = (1.0 if kick else 0.0) if is_striker else float(dive)
            put(act_topic, at, {**stamp, "dx": dx, "dy": dy, "dtheta": dtheta, "command": command})
            sensed = {f: row[i] for f, i in obs}
            flags = {"kicked": kicked, "opponent_dived": tick > dive_tick}
            put(obs_topic, at, {**stamp, **sensed, **flags})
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
        w.flush()
        start = end + TRIAL_GAP_S
    w.w.finish()
    return w.counts
