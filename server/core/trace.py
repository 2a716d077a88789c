"""The trace of a trial: one row per control tick, plus events and annotations.

A row holds, at the start of tick k: the time, the true poses of both robots,
the ball, both actions applied at k, the observation each side received at k,
and d*. Rows are plain tuples (cheap to append in the tick loop); ``to_json``
gives named columns for files, the database and the wire.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from server.core.types import Action, Event, Observation, Pose, Vec2

POSE = ("x", "y", "theta")
ACTION = ("dx", "dy", "dtheta", "kick", "dive")
OBS = (
    *("own_x", "own_y", "own_theta", "opp_x", "opp_y", "opp_theta"),
    *("ball_x", "ball_y", "ball_vx", "ball_vy"),
)
COLUMNS: tuple[str, ...] = (
    "tick",
    "t",
    *(f"striker_{c}" for c in POSE),
    *(f"keeper_{c}" for c in POSE),
    "ball_x",
    "ball_y",
    "ball_vx",
    "ball_vy",
    *(f"{role}_action_{c}" for role in ("striker", "keeper") for c in ACTION),
    *(f"{role}_obs_{c}" for role in ("striker", "keeper") for c in OBS),
    "d_star",
)

Row = tuple[float | int | bool | None, ...]


def obs_fields(o: Observation) -> tuple[float, ...]:
    return (*o.own, *o.opponent, *o.ball, *o.ball_velocity)


def action_fields(a: Action) -> tuple[float | int | bool, ...]:
    return (a.dx, a.dy, a.dtheta, int(a.kick), a.dive)


TickRecord = tuple[
    int, float, Pose, Pose, Vec2, Vec2, Action, Action, Observation, Observation, float | None
]


def flatten(r: TickRecord) -> Row:
    tick, t, s, k, ball, ball_v, sa, ka, so, ko, d = r
    return (
        tick,
        t,
        *s,
        *k,
        *ball,
        *ball_v,
        *action_fields(sa),
        *action_fields(ka),
        *obs_fields(so),
        *obs_fields(ko),
        d,
    )


@dataclass(slots=True)
class Trace:
    """``ticks`` keeps the tick loop's objects as they are; ``rows`` flattens them on demand."""

    ticks: list[TickRecord] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    annotations: list[tuple[int, str, dict[str, object]]] = field(default_factory=list)
    _rows: list[Row] = field(default_factory=list)

    def append(
        self,
        tick: int,
        t: float,
        striker: Pose,
        keeper: Pose,
        ball: Vec2,
        ball_v: Vec2,
        sa: Action,
        ka: Action,
        so: Observation,
        ko: Observation,
        d_star: float | None,
    ) -> None:
        self.ticks.append((tick, t, striker, keeper, ball, ball_v, sa, ka, so, ko, d_star))

    @property
    def rows(self) -> list[Row]:
        """One flat row per tick, in ``COLUMNS`` order."""
        if len(self._rows) < len(self.ticks):
            self._rows.extend(flatten(r) for r in self.ticks[len(self._rows) :])
        return self._rows

    def column(self, name: str) -> list[float | int | bool | None]:
        i = COLUMNS.index(name)
        return [r[i] for r in self.rows]

    def to_json(self) -> dict[str, object]:
        return {
            "columns": list(COLUMNS),
            "rows": [list(r) for r in self.rows],
            "events": [
                {"tick": e.tick, "t": e.t, "kind": e.kind, "detail": e.detail} for e in self.events
            ],
            "annotations": [
                {"tick": k, "role": role, "data": data} for k, role, data in self.annotations
            ],
        }
