"""Types of the penalty game core, shared with the protocol and the agents.

All poses are in the field frame of ``geometry.py`` (metres, radians). Small
vectors are NamedTuples rather than dataclasses: the tick loop builds several
per tick and a tuple is several times cheaper to create; they are immutable all
the same.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import NamedTuple, cast


class Role(enum.StrEnum):
    STRIKER = "striker"
    KEEPER = "keeper"

    @property
    def other(self) -> Role:
        return Role.KEEPER if self is Role.STRIKER else Role.STRIKER


class Outcome(enum.StrEnum):
    GOAL = "goal"
    SAVED = "saved"
    MISSED = "missed"
    TIMEOUT = "timeout"
    CONCEDED = "conceded"  # a player gave the trial up before the kick (server only)


class Pose(NamedTuple):
    x: float
    y: float
    theta: float


class Vec2(NamedTuple):
    x: float
    y: float


class Action(NamedTuple):
    """One control input, the paper's action vector plus the two discrete commands.

    ``dx``, ``dy``, ``dtheta`` are fractions of the robot's maximum speed in its
    own frame (forward, left, counter-clockwise), each in [-1, 1]. ``kick`` is the
    striker's single straight kick, ``dive`` the keeper's dive: +1 to its left
    (+y of the keeper's own frame), -1 to its right, 0 none. A command for the
    other role is ignored by the core; the server rejects it at the boundary.
    """

    dx: float = 0.0
    dy: float = 0.0
    dtheta: float = 0.0
    kick: bool = False
    dive: int = 0


NEUTRAL = Action()


def sanitize_action(a: Action) -> Action:
    """Any agent's action as plain Python values: floats clamped to [-1, 1], NaN or
    infinite components 0 (the neutral input), ``kick`` a bool, ``dive`` -1, 0 or 1.

    This is the one boundary between an agent and everything after it: the
    physics, the trace, the records and the wire see only what comes out of
    here. Agents may compute with numpy, so numpy scalars (and any sequence of
    up to five numbers) come in and Python floats come out; a frame encoder
    never meets a type it cannot encode. The network boundary rejects NaN and
    out-of-range inputs with an error instead (see docs/protocol.md);
    in-process agents are clamped, which is what a gamepad would do.
    """
    if type(a) is Action:
        dx, dy, dtheta, kick, dive = a
        if (
            type(dx) is float
            and type(dy) is float
            and type(dtheta) is float
            and type(kick) is bool
            and type(dive) is int
            and -1.0 <= dx <= 1.0
            and -1.0 <= dy <= 1.0
            and -1.0 <= dtheta <= 1.0
            and -1 <= dive <= 1
        ):
            return a  # the common case: already plain and valid (NaN fails every comparison)
    return _plain_action(a)


def _plain_action(a: object) -> Action:
    if not isinstance(a, Iterable):
        raise TypeError(f"an action must be an Action, not {type(a).__name__}")
    parts = tuple(a)
    if len(parts) > 5:
        raise TypeError(f"an action has at most 5 parts, not {len(parts)}")
    dx, dy, dtheta, kick, dive = parts + (0.0, 0.0, 0.0, False, 0)[len(parts) :]
    return Action(_unit(dx), _unit(dy), _unit(dtheta), bool(kick), _dive(dive))


def _unit(v: object) -> float:
    f = float(v)  # type: ignore[arg-type]
    if not math.isfinite(f):
        return 0.0
    return -1.0 if f < -1.0 else 1.0 if f > 1.0 else f


def _dive(v: object) -> int:
    try:
        f = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return 0
    return int(f) if f in (-1.0, 0.0, 1.0) else 0


def plain_annotation(note: dict[str, object]) -> dict[str, object]:
    """``plain_json`` of an agent's annotation dict (see there)."""
    return cast(dict[str, object], plain_json(note))


def plain_json(value: object) -> object:
    """An agent's annotation as plain JSON values (numpy scalars and arrays included).

    Annotations go to the trace, the records and the wire; an agent computing
    with numpy may hand back ``np.float64`` or arrays. Non-finite floats become
    None (JSON has no NaN); keys become strings; anything else unknown, its
    ``str``. Plain values pass through unchanged, so the common case costs a walk.
    """
    if value is None or isinstance(value, str | bool | int):
        if type(value) in (str, bool, int) or value is None:
            return value
        return str(value) if isinstance(value, str) else int(value)  # subclasses, e.g. StrEnum
    if type(value) is float:
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): plain_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain_json(v) for v in value]
    tolist = getattr(value, "tolist", None)  # numpy scalars and arrays
    if callable(tolist):
        return plain_json(tolist())
    if isinstance(value, float):
        return plain_json(float(value))
    return str(value)


class Observation(NamedTuple):
    """What one robot senses at a control tick (section 4.1 of the paper).

    ``own`` is the robot's own pose with estimation noise. ``opponent`` is the
    opponent's pose as exchanged over the robots' network: ``opponent_delay_s``
    old and noisy. ``ball`` and ``ball_velocity`` come from the robot's camera:
    noisy, not delayed. With ``full_visibility`` everything is exact and current.
    """

    tick: int
    t: float
    own: Pose
    opponent: Pose
    ball: Vec2
    ball_velocity: Vec2
    kicked: bool
    opponent_dived: bool
    opponent_delay_s: float


class WorldState(NamedTuple):
    """The true state, for spectators, referees and traces."""

    tick: int
    t: float
    striker: Pose
    keeper: Pose
    ball: Vec2
    ball_velocity: Vec2
    kicked: bool
    keeper_dive: int  # the dive, in the keeper's own frame: +1 its left, -1 its right, 0 none
    d_star: float | None


class Event(NamedTuple):
    """Something the referee saw at a tick: kick, dive, touch, outcome."""

    tick: int
    t: float
    kind: str
    detail: dict[str, object]


@dataclass(frozen=True, slots=True)
class RobotLimits:
    """Walking limits of a NAO-like robot.

    Walking NAOs of the paper's era (B-Human-style omnidirectional walks) reach
    roughly 0.2-0.25 m/s forward, less backward and sideways, and turn at
    roughly 0.5-1.0 rad/s. Within that range we use 0.22 m/s forward, 0.15 m/s
    backward, 0.25 m/s sideways and 0.8 rad/s turning: the sideways and turning
    figures were calibrated so that a feint beats HAG about half the time and a
    straight corner shot almost never (README, "Calibration"). Accelerations of
    0.5 m/s^2 and 3 rad/s^2 make the robot speed up over a few steps, as a
    walking engine does.
    """

    forward: float = 0.22
    backward: float = 0.15
    sideways: float = 0.25
    turn: float = 0.8
    accel: float = 0.5
    turn_accel: float = 3.0


@dataclass(frozen=True, slots=True)
class KickConfig:
    """The striker's single straight kick."""

    reach: float = 0.10  # ball surface to robot body, in front of the robot
    half_width: float = 0.07  # lateral window of the foot, robot frame
    speed: float = 1.6  # m/s given to the ball
    speed_noise: float = 0.10  # standard deviation, m/s
    direction_noise: float = 0.05  # standard deviation, rad (about 3 degrees)
    windup_s: float = 0.60  # from the command to the foot touching the ball (NAO kicks are slow)


@dataclass(frozen=True, slots=True)
class DiveConfig:
    fall_s: float = 0.40  # from the command to the leg being on the ground
    down_s: float = 5.0  # the keeper lies committed for this long


@dataclass(frozen=True, slots=True)
class SensingConfig:
    """How one robot senses the world (see sensing.py for the model)."""

    opponent_delay_s: float = 0.20
    own_pose_noise: float = 0.05  # m, standard deviation of the localisation error
    own_heading_noise: float = 0.08  # rad
    localisation_tau_s: float = 1.5  # correlation time of the localisation error
    opponent_pose_noise: float = 0.01  # m, white noise added in the exchange
    opponent_heading_noise: float = 0.02  # rad
    ball_noise: float = 0.01  # m
    ball_velocity_noise: float = 0.05  # m/s
    full_visibility: bool = False


@dataclass(frozen=True, slots=True)
class TrialConfig:
    """Everything a trial depends on besides its seed and the agents' actions."""

    control_dt: float = 0.02  # 50 Hz control
    physics_substeps: int = 2  # physics at 100 Hz
    time_limit_s: float = 60.0
    settle_limit_s: float = 8.0  # after the kick, time for the ball to come to rest
    ball_deceleration: float = 0.35  # m/s^2, rolling friction on carpet
    ball_rest_speed: float = 0.02  # m/s under which a rolling ball has stopped
    geometry_name: str = "spl"
    limits: RobotLimits = field(default_factory=RobotLimits)
    kick: KickConfig = field(default_factory=KickConfig)
    dive: DiveConfig = field(default_factory=DiveConfig)
    striker_sensing: SensingConfig = field(default_factory=SensingConfig)
    keeper_sensing: SensingConfig = field(default_factory=SensingConfig)

    def validate(self) -> None:
        """Raise ValueError with a one-line reason for a config the core cannot run."""
        checks = [
            (self.control_dt > 0 and math.isfinite(self.control_dt), "control_dt must be > 0"),
            (1 <= self.physics_substeps <= 100, "physics_substeps must be in 1..100"),
            (0 < self.time_limit_s <= 3600, "time_limit_s must be in (0, 3600]"),
            (self.settle_limit_s > 0, "settle_limit_s must be > 0"),
            (self.ball_deceleration >= 0, "ball_deceleration must be >= 0"),
        ]
        for s in (self.striker_sensing, self.keeper_sensing):
            checks.append((0 <= s.opponent_delay_s <= 5.0, "opponent_delay_s must be in [0, 5]"))
            checks.append((s.localisation_tau_s > 0, "localisation_tau_s must be > 0"))
            noises = (
                s.own_pose_noise,
                s.own_heading_noise,
                s.opponent_pose_noise,
                s.opponent_heading_noise,
                s.ball_noise,
                s.ball_velocity_noise,
            )
            checks.append((all(n >= 0 and math.isfinite(n) for n in noises), "noise must be >= 0"))
        for ok, why in checks:
            if not ok:
                raise ValueError(why)


@dataclass(frozen=True, slots=True)
class TrialResult:
    index: int
    seed: int
    outcome: Outcome
    duration_s: float
    kick_time_s: float | None
    final_d_star_m: float | None

    def to_json(self) -> dict[str, object]:
        return {
            "index": self.index,
            "seed": self.seed,
            "outcome": self.outcome.value,
            "duration_s": round(self.duration_s, 6),
            "kick_time_s": None if self.kick_time_s is None else round(self.kick_time_s, 6),
            "final_d_star_m": None
            if self.final_d_star_m is None
            else round(self.final_d_star_m, 6),
        }
