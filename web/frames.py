"""What the viewer draws at one instant, read from the wire or from a stored trace.

A ``ViewFrame`` is the true world at one control tick (field frame of
``arena_core/geometry.py``: metres, radians). Live frames come from the
server's spectator ``state`` messages (``WorldState`` fields as JSON), replay
frames from ``Trace.to_json()``. Both readers accept poses as ``{"x", "y",
"theta"}`` objects or ``[x, y, theta]`` lists and raise ``ValueError`` with a
one-line reason for anything else, so one malformed message never reaches the
scene.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from arena_core.types import Pose, Vec2


@dataclass(frozen=True, slots=True)
class ViewFrame:
    tick: int
    t: float
    striker: Pose
    keeper: Pose
    ball: Vec2
    kicked: bool = False
    keeper_dive: int = 0  # keeper's own frame: +1 its left, -1 its right
    d_star: float | None = None


def _number(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{what} is not a number: {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{what} is not finite: {value!r}")
    return v


def _pair(value: object, what: str, names: tuple[str, ...]) -> tuple[float, ...]:
    if isinstance(value, Mapping):
        try:
            return tuple(_number(value[n], f"{what}.{n}") for n in names)
        except KeyError as e:
            raise ValueError(f"{what} has no {e.args[0]!r}") from None
    if isinstance(value, Sequence) and not isinstance(value, str) and len(value) == len(names):
        return tuple(_number(v, f"{what}[{i}]") for i, v in enumerate(value))
    raise ValueError(f"{what} is not a {'/'.join(names)} object: {value!r}")


def read_pose(value: object, what: str) -> Pose:
    return Pose(*_pair(value, what, ("x", "y", "theta")))


def read_vec(value: object, what: str) -> Vec2:
    return Vec2(*_pair(value, what, ("x", "y")))


def _optional_number(value: object, what: str) -> float | None:
    return None if value is None else _number(value, what)


def frame_from_state(state: Mapping[str, Any]) -> ViewFrame:
    """A frame from a ``WorldState``-like dict that holds its own ``tick`` and ``t``."""
    if not isinstance(state, Mapping):
        raise ValueError(f"state is not an object: {state!r}")
    return frame_from_state_message(
        {"tick": state.get("tick"), "t": state.get("t"), "state": state}
    )


def frame_from_state_message(msg: Mapping[str, Any]) -> ViewFrame:
    """A frame from the server's spectator ``state`` message (docs/protocol.md, 3.2)."""
    state = msg.get("state") if isinstance(msg, Mapping) else None
    if not isinstance(state, Mapping):
        raise ValueError("a state message needs a 'state' object")
    try:
        dive = int(_number(state.get("keeper_dive", 0), "keeper_dive"))
        return ViewFrame(
            tick=int(_number(msg["tick"], "tick")),
            t=_number(msg["t"], "t"),
            striker=read_pose(state["striker"], "striker"),
            keeper=read_pose(state["keeper"], "keeper"),
            ball=read_vec(state["ball"], "ball"),
            kicked=bool(state.get("kicked", False)),
            keeper_dive=dive if dive in (-1, 0, 1) else 0,
            d_star=_optional_number(state.get("d_star"), "d_star"),
        )
    except KeyError as e:
        raise ValueError(f"state has no {e.args[0]!r}") from None


# The actions the plots draw, in this order: each a fraction of the top speed, in [-1, 1].
ACTIONS = ("striker dx", "striker dy", "striker dtheta", "keeper dx", "keeper dy", "keeper dtheta")
Actions = tuple[float, float, float, float, float, float]
NO_ACTIONS: Actions = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def actions_from_state_message(msg: Mapping[str, Any]) -> Actions:
    """Both actions of a ``state`` message (``actions.striker`` / ``.keeper``); zeros if absent."""
    acts = msg.get("actions") if isinstance(msg, Mapping) else None
    out: list[float] = []
    for role in ("striker", "keeper"):
        a = acts.get(role) if isinstance(acts, Mapping) else None
        for c in ("dx", "dy", "dtheta"):
            v = a.get(c) if isinstance(a, Mapping) else None
            ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            out.append(float(v) if ok else 0.0)  # type: ignore[arg-type]
    return (out[0], out[1], out[2], out[3], out[4], out[5])


@dataclass(frozen=True, slots=True)
class Note:
    """One agent annotation: the role that wrote it and its JSON data."""

    tick: int
    role: str
    data: Mapping[str, Any]


@dataclass(frozen=True, slots=True)
class TraceFrames:
    """A stored trial as frames, with its events and annotations, for scrubbing."""

    frames: tuple[ViewFrame, ...]
    events: tuple[Mapping[str, Any], ...] = ()
    notes: tuple[Note, ...] = ()
    _note_ticks: tuple[int, ...] = field(default=(), repr=False)
    # Per frame, for the plots: both robots' actions (ACTIONS order) and the keeper's
    # (x, y) as the striker estimated it (None where the trace has no observation).
    actions: tuple[Actions, ...] = ()
    keeper_estimates: tuple[tuple[float, float] | None, ...] = ()

    @property
    def duration_s(self) -> float:
        return self.frames[-1].t if self.frames else 0.0

    def index_at(self, t: float) -> int:
        """Index of the last frame at or before time ``t`` (clamped to the trial)."""
        if not self.frames:
            raise ValueError("the trace has no frames")
        times = [f.t for f in self.frames]
        return max(0, min(len(times) - 1, bisect.bisect_right(times, t) - 1))

    def note_at(self, tick: int, role: str | None = None) -> Note | None:
        """The newest annotation written at or before ``tick`` (by ``role`` if given)."""
        i = bisect.bisect_right(self._note_ticks, tick)
        while i > 0:
            i -= 1
            n = self.notes[i]
            if role is None or n.role == role:
                return n
        return None

    def merged_note_at(self, tick: int, role: str) -> dict[str, Any] | None:
        """Every annotation of ``role`` up to ``tick`` merged, newest keys winning.

        An agent may send a key once and leave it out later (the BIS striker
        names its target regions only in its first annotation of a set).
        """
        merged: dict[str, Any] = {}
        end = bisect.bisect_right(self._note_ticks, tick)
        for n in self.notes[:end]:
            if n.role == role:
                merged.update(n.data)
        return merged or None

    def d_star_series(self, upto: int | None = None) -> tuple[list[float], list[float]]:
        """Times and d* of the frames up to index ``upto`` (inclusive), where d* is defined."""
        frames = self.frames if upto is None else self.frames[: upto + 1]
        defined = [(f.t, f.d_star) for f in frames if f.d_star is not None]
        return [t for t, _ in defined], [d for _, d in defined]


def _event_ticks(events: Sequence[Mapping[str, Any]], kind: str) -> list[tuple[int, Mapping]]:
    return [(int(e.get("tick", 0)), e.get("detail") or {}) for e in events if e.get("kind") == kind]


def frames_from_trace(trace: Mapping[str, Any]) -> TraceFrames:
    """Frames from ``Trace.to_json()``.

    A trace row has no dive or kick flag of its own; they are rebuilt from the
    trace's ``dive`` and ``kick`` events (a dive lasts to the end of the trial,
    as in the core).
    """
    try:
        columns = list(trace["columns"])
        rows = trace["rows"]
    except (KeyError, TypeError):
        raise ValueError("a trace needs 'columns' and 'rows'") from None
    need = ("tick", "t", "striker_x", "keeper_x", "ball_x", "d_star")
    missing = [c for c in need if c not in columns]
    if missing:
        raise ValueError(f"trace has no column {missing[0]!r}")
    col = {name: i for i, name in enumerate(columns)}
    events = tuple(e for e in trace.get("events", []) if isinstance(e, Mapping))
    dives = _event_ticks(events, "dive")
    kicks = _event_ticks(events, "kick")
    dive_tick, dive_side = (dives[0][0], int(dives[0][1].get("side", 0))) if dives else (None, 0)
    kick_tick = kicks[0][0] if kicks else None
    frames = []
    actions: list[Actions] = []
    estimates: list[tuple[float, float] | None] = []
    act_cols = [
        col.get(f"{role}_action_{c}")
        for role in ("striker", "keeper")
        for c in ("dx", "dy", "dtheta")
    ]
    est_cols = (col.get("striker_obs_opp_x"), col.get("striker_obs_opp_y"))
    for r in rows:
        if len(r) != len(columns):
            raise ValueError(f"trace row has {len(r)} values for {len(columns)} columns")
        tick = int(r[col["tick"]])

        def pose(prefix: str, r: Sequence[Any] = r) -> Pose:
            return Pose(*(float(r[col[f"{prefix}_{c}"]]) for c in ("x", "y", "theta")))

        d = r[col["d_star"]]
        frames.append(
            ViewFrame(
                tick=tick,
                t=float(r[col["t"]]),
                striker=pose("striker"),
                keeper=pose("keeper"),
                ball=Vec2(float(r[col["ball_x"]]), float(r[col["ball_y"]])),
                kicked=kick_tick is not None and tick >= kick_tick,
                keeper_dive=dive_side if dive_tick is not None and tick >= dive_tick else 0,
                d_star=None if d is None else float(d),
            )
        )
        a = [float(r[i]) if i is not None and r[i] is not None else 0.0 for i in act_cols]
        actions.append((a[0], a[1], a[2], a[3], a[4], a[5]))
        ex, ey = (r[i] if i is not None else None for i in est_cols)
        estimates.append(None if ex is None or ey is None else (float(ex), float(ey)))
    notes = sorted(
        (
            Note(int(a.get("tick", 0)), str(a.get("role", "")), a.get("data") or {})
            for a in trace.get("annotations", [])
            if isinstance(a, Mapping) and isinstance(a.get("data"), Mapping)
        ),
        key=lambda n: n.tick,
    )
    return TraceFrames(
        tuple(frames),
        events,
        tuple(notes),
        tuple(n.tick for n in notes),
        tuple(actions),
        tuple(estimates),
    )
