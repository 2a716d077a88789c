"""The trace of a trial: one row per control tick, plus events and annotations.

A row holds, at the start of tick k: the time, the true poses of both robots,
the ball, both actions applied at k, the observation each side received at k,
and d*. Rows are plain numbers in one flat list (cheap to append in the tick
loop, and nothing for the garbage collector); ``rows`` gives tuples, ``to_json``
gives named columns for files, the database and the wire.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from arena_core.types import Action, Event, Observation, Pose, Vec2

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
WIDTH = len(COLUMNS)


@dataclass(slots=True)
class Trace:
    """Rows of plain numbers, kept as one flat list: ``WIDTH`` values a tick.

    Flat, because every container the tick loop keeps is work for the cyclic
    garbage collector: the tick loop's NamedTuples kept alive were tens of
    thousands of tracked objects per trial for every full collection to walk
    (seen as 100 ms pauses in the server's realtime loop), and a tuple per row,
    though untracked after its first collection, still had its 43 values
    visited by it, and its freeing at the end of a trial postponed the next
    young collection (CPython counts frees of any container against it), so
    the server's young collections grew to thousands of objects and 2-5 ms.
    One list per trial is one object. ``rows`` gives the tuples.
    """

    flat: list[float | int | None] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    annotations: list[tuple[int, str, dict[str, object]]] = field(default_factory=list)

    @property
    def ticks(self) -> int:
        return len(self.flat) // WIDTH

    @property
    def rows(self) -> list[Row]:
        """The rows as tuples, in ``COLUMNS`` order (a new list each time)."""
        f, w = self.flat, WIDTH
        return [tuple(f[i : i + w]) for i in range(0, len(f), w)]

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
        self.flat += (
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

    def actions(self, role: str) -> list[Action]:
        """The actions ``role`` ("striker" or "keeper") applied, tick by tick."""
        f, w = self.flat, WIDTH
        i = COLUMNS.index(f"{role}_action_dx")
        return [
            Action(f[j], f[j + 1], f[j + 2], bool(f[j + 3]), f[j + 4])  # type: ignore[arg-type]
            for j in range(i, len(f), w)
        ]

    def column(self, name: str) -> list[float | int | bool | None]:
        return self.flat[COLUMNS.index(name) :: WIDTH]

    def to_json(self) -> dict[str, object]:
        return {
            "columns": list(COLUMNS),
            "rows": [self.flat[i : i + WIDTH] for i in range(0, len(self.flat), WIDTH)],
            "events": [
                {"tick": e.tick, "t": e.t, "kind": e.kind, "detail": e.detail} for e in self.events
            ],
            "annotations": [
                {"tick": k, "role": role, "data": data} for k, role, data in self.annotations
            ],
        }
