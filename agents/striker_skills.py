"""Walking skills shared by the scripted strikers: line up behind the ball and kick.

``line_up(obs, aim, geometry)`` returns the walk that brings the striker to the
spot behind the ball from which a straight kick goes along heading ``aim``,
turning on the way; ``ready_to_kick`` says when that spot and heading are
reached. The geometry of the kick zone is the core's (see ``KickConfig``).
"""

from __future__ import annotations

import math
from typing import Any

from arena_core.geometry import FieldGeometry, wrap_angle
from arena_core.types import Action, Observation

STAND_OFF = 0.05  # m between the robot's body and the ball when lined up
POS_GAIN = 8.0
TURN_GAIN = 3.0
_cos, _sin, _atan2, _hypot = math.cos, math.sin, math.atan2, math.hypot
_new: Any = tuple.__new__  # an Action without its Python-level __new__: the tick loop's cost


def aim_at(obs: Observation, target: tuple[float, float]) -> float:
    """Heading from the ball to a point (for example a spot inside a goal corner)."""
    return math.atan2(target[1] - obs.ball.y, target[0] - obs.ball.x)


def kick_spot(obs: Observation, aim: float, g: FieldGeometry) -> tuple[float, float]:
    d = g.robot_radius + g.ball_radius + STAND_OFF
    return (obs.ball.x - d * _cos(aim), obs.ball.y - d * _sin(aim))


def line_up(obs: Observation, aim: float, g: FieldGeometry, speed: float = 1.0) -> Action:
    return _line_up(obs, aim, g, kick_spot(obs, aim, g), speed)


def _line_up(
    obs: Observation, aim: float, g: FieldGeometry, spot: tuple[float, float], speed: float
) -> Action:
    ox, oy, oth = obs.own
    ballx, bally = obs.ball
    ex, ey = spot[0] - ox, spot[1] - oy
    # Keep clear of the ball while circling it: push away when too close and
    # not yet behind it.
    bx, by = ballx - ox, bally - oy
    dist_ball = _hypot(bx, by)
    if dist_ball < g.robot_radius + g.ball_radius + 0.03 and not (
        _cos(_atan2(by, bx) - aim) > 0.9  # behind the ball
    ):
        ex -= 0.5 * bx / max(dist_ball, 1e-6)
        ey -= 0.5 * by / max(dist_ball, 1e-6)
    c, s = _cos(oth), _sin(oth)
    lx = c * ex + s * ey
    ly = -s * ex + c * ey
    turn = wrap_angle(aim - oth)
    return _new(
        Action,
        (
            _clip(POS_GAIN * lx) * speed,
            _clip(POS_GAIN * ly) * speed,
            _clip(TURN_GAIN * turn) * speed,
            False,
            0,
        ),
    )


def ready_to_kick(
    obs: Observation, aim: float, g: FieldGeometry, tol_pos: float = 0.03, tol_angle: float = 0.06
) -> bool:
    return _ready(obs, aim, kick_spot(obs, aim, g), tol_pos, tol_angle)


def _ready(
    obs: Observation, aim: float, spot: tuple[float, float], tol_pos: float, tol_angle: float
) -> bool:
    ox, oy, oth = obs.own
    return _hypot(spot[0] - ox, spot[1] - oy) < tol_pos and abs(wrap_angle(aim - oth)) < tol_angle


def approach(obs: Observation, aim: float, g: FieldGeometry) -> tuple[bool, Action | None]:
    """``ready_to_kick`` with the default tolerances, and ``line_up`` when not ready.

    One call for the scripted strikers' tick: the kick spot is worked out once.
    The action is None when the striker is ready (the caller kicks or holds).
    """
    spot = kick_spot(obs, aim, g)
    if _ready(obs, aim, spot, 0.03, 0.06):
        return True, None
    return False, _line_up(obs, aim, g, spot, 1.0)


def _clip(v: float) -> float:
    # max(-1.0, min(1.0, v)) without the two calls, NaN included (it gives 1.0).
    m = v if v < 1.0 else 1.0
    return m if m > -1.0 else -1.0


FOOT_MARGIN = 0.02  # m kept inside the foot's window when judging "at my foot"


def ball_at_foot(obs: Observation, g: FieldGeometry) -> bool:
    """Whether the ball looks kickable: in front, 0 to 8 cm off the body, 5 cm sideways.

    A player's judgement, from its own (noisy) observation: a little inside the
    core's foot window (``KickConfig``: 10 cm reach, 7 cm half width), since an
    agent is not told the referee's exact figures.
    """
    dx, dy = obs.ball.x - obs.own.x, obs.ball.y - obs.own.y
    c, s = math.cos(obs.own.theta), math.sin(obs.own.theta)
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    near = g.robot_radius + g.ball_radius
    return near - 0.01 <= lx <= near + 0.10 - FOOT_MARGIN and abs(ly) <= 0.07 - FOOT_MARGIN
