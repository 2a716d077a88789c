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


@dataclass(slots=True)
class Trace:
    """Rows of plain floats, flattened as each tick is appended.

    Flat tuples of numbers are what the garbage collector can untrack; keeping
    the tick loop's NamedTuples alive instead would leave tens of thousands of
    tracked objects per trial for every full collection to walk (seen as
    100 ms pauses in the server's realtime loop).
    """

    rows: list[Row] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    annotations: list[tuple[int, str, dict[str, object]]] = field(default_factory=list)

    def append(
        self,
        tick: int,
        t: float,
        state: tuple[Pose, Pose, Vec2, Vec2],
        sa: Action,
        ka: Action,
        so: Observation,
        ko: Observation,
        d_star: float | None,
    ) -> None:
        """One tick: ``state`` is (striker, keeper, ball, ball velocity), true values."""
        striker, keeper, ball, ball_v = state
        so_own, so_opp, so_ball, so_vel = so[2:6]
        ko_own, ko_opp, ko_ball, ko_vel = ko[2:6]
        self.rows.append(
            (
                tick,
                t,
                *striker,
                *keeper,
                *ball,
                *ball_v,
                sa[0],
                sa[1],
                sa[2],
                1 if sa[3] else 0,
                sa[4],
                ka[0],
                ka[1],
                ka[2],
                1 if ka[3] else 0,
                ka[4],
                *so_own,
                *so_opp,
                *so_ball,
                *so_vel,
                *ko_own,
                *ko_opp,
                *ko_ball,
                *ko_vel,
                d_star,
            )
        )

    def actions(self, role: str) -> list[Action]:
        """The actions ``role`` ("striker" or "keeper") applied, tick by tick."""
        i = COLUMNS.index(f"{role}_action_dx")
        return [Action(r[i], r[i + 1], r[i + 2], bool(r[i + 3]), r[i + 4]) for r in self.rows]  # type: ignore[arg-type]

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
