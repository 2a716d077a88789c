"""Core values to wire messages (``arena_core.protocol`` models), encoded once per tick.

A frame is encoded once and the same text goes to every client that gets it.
"""

from __future__ import annotations

import msgspec

from arena_core.protocol import (
    ActionMsg,
    AnnotationFrame,
    EventMsg,
    ObservationMsg,
    PoseMsg,
    VecMsg,
    WorldStateMsg,
    encode,
)
from arena_core.types import Action, Event, Observation, Pose, Vec2, WorldState


def pose_msg(p: Pose) -> PoseMsg:
    return PoseMsg(x=p.x, y=p.y, theta=p.theta)


def vec_msg(v: Vec2) -> VecMsg:
    return VecMsg(x=v.x, y=v.y)


def action_msg(a: Action) -> ActionMsg:
    return ActionMsg(dx=a.dx, dy=a.dy, dtheta=a.dtheta, kick=bool(a.kick), dive=int(a.dive))


def observation_msg(o: Observation) -> ObservationMsg:
    return ObservationMsg(
        own=pose_msg(o.own),
        opponent=pose_msg(o.opponent),
        ball=vec_msg(o.ball),
        ball_velocity=vec_msg(o.ball_velocity),
        kicked=o.kicked,
        opponent_dived=o.opponent_dived,
        opponent_delay_s=o.opponent_delay_s,
    )


def state_msg(s: WorldState) -> WorldStateMsg:
    return WorldStateMsg(
        striker=pose_msg(s.striker),
        keeper=pose_msg(s.keeper),
        ball=vec_msg(s.ball),
        ball_velocity=vec_msg(s.ball_velocity),
        kicked=s.kicked,
        keeper_dive=s.keeper_dive,  # type: ignore[arg-type]
        d_star=s.d_star,
    )


# Frames go out every tick to every client, so they are built as plain dicts and
# dumped by msgspec (about 1 us a frame, against 12 us for the json module and more
# for validating models); tests/server/test_encoding.py checks that they parse back
# to the protocol's models. Floats are written in their shortest round-trip form.


def _pose(p: Pose) -> dict[str, float]:
    return {"x": p.x, "y": p.y, "theta": p.theta}


def _vec(v: Vec2) -> dict[str, float]:
    return {"x": v.x, "y": v.y}


def _action(a: Action) -> dict[str, object]:
    return {"dx": a.dx, "dy": a.dy, "dtheta": a.dtheta, "kick": bool(a.kick), "dive": int(a.dive)}


_ENCODER = msgspec.json.Encoder()


def _dumps(obj: dict[str, object]) -> str:
    return _ENCODER.encode(obj).decode()


def observation_frame(trial: int, o: Observation, time_left_s: float, ack_seq: int | None) -> str:
    return _dumps(
        {
            "type": "observation",
            "trial": trial,
            "tick": o.tick,
            "t": o.t,
            "time_left_s": time_left_s,
            "obs": {
                "own": _pose(o.own),
                "opponent": _pose(o.opponent),
                "ball": _vec(o.ball),
                "ball_velocity": _vec(o.ball_velocity),
                "kicked": bool(o.kicked),
                "opponent_dived": bool(o.opponent_dived),
                "opponent_delay_s": o.opponent_delay_s,
            },
            "ack_seq": ack_seq,
        }
    )


def state_frame(
    trial: int,
    s: WorldState,
    time_left_s: float,
    actions: tuple[Action, Action],
    acks: tuple[int | None, int | None],
) -> str:
    return _dumps(
        {
            "type": "state",
            "trial": trial,
            "tick": s.tick,
            "t": s.t,
            "time_left_s": time_left_s,
            "state": {
                "striker": _pose(s.striker),
                "keeper": _pose(s.keeper),
                "ball": _vec(s.ball),
                "ball_velocity": _vec(s.ball_velocity),
                "kicked": bool(s.kicked),
                "keeper_dive": int(s.keeper_dive),
                "d_star": s.d_star,
            },
            "actions": {"striker": _action(actions[0]), "keeper": _action(actions[1])},
            "ack_seq": {"striker": acks[0], "keeper": acks[1]},
        }
    )


def core_event(trial: int, e: Event) -> str:
    return encode(EventMsg(kind=e.kind, trial=trial, tick=e.tick, t=e.t, detail=dict(e.detail)))  # type: ignore[arg-type]


def event(kind: str, trial: int, tick: int, t: float, detail: dict[str, object]) -> str:
    return encode(EventMsg(kind=kind, trial=trial, tick=tick, t=t, detail=detail))  # type: ignore[arg-type]


def annotation(trial: int, tick: int, role: str, data: dict[str, object]) -> str:
    return encode(AnnotationFrame(trial=trial, tick=tick, role=role, data=data))  # type: ignore[arg-type]
