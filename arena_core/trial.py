"""One penalty trial, stepped a control tick at a time.

``PenaltyTrial(config, seed)`` sets up figure 5(b): ball on the penalty mark,
striker behind it facing the goal, keeper centred on its goal line. Then, each
control tick: read ``observation(role)`` for both robots, call
``step(striker_action, keeper_action)``; stop when ``outcome`` is set and read
``result()`` and ``trace``. No clock and no I/O: the server, the tournament and
the tests all drive this same loop. All randomness comes from generators
spawned from the trial's seed (kick noise, each robot's sensing), so the same
seed and the same actions give a bit-identical trace.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from typing import Any

import numpy as np
import pymunk

from arena_core import chipmunk
from arena_core.field import (
    CT_BALL,
    CT_KEEPER,
    CT_POST,
    add_dive_leg,
    build_field,
    release_field,
)
from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry, wrap_angle
from arena_core.metrics import d_star
from arena_core.referee import Referee
from arena_core.robots import Walk, ball_in_reach
from arena_core.sensing import Sensor
from arena_core.trace import Trace
from arena_core.types import (
    NEUTRAL,
    Action,
    Event,
    Observation,
    Outcome,
    Pose,
    Role,
    TrialConfig,
    TrialResult,
    Vec2,
    WorldState,
    sanitize_action,
)

KICK_FOLLOW_THROUGH_S = 0.4
_PI = math.pi
_new: Any = tuple.__new__  # NamedTuples without their Python-level __new__ (see sensing.py)
get_position = chipmunk.get_position
get_angle = chipmunk.get_angle
get_velocity = chipmunk.get_velocity
set_velocity = chipmunk.set_velocity
set_angular_velocity = chipmunk.set_angular_velocity


class TrialOver(RuntimeError):
    """``step`` was called after the referee gave the outcome."""


class PenaltyTrial:
    def __init__(
        self,
        config: TrialConfig | None = None,
        seed: int = 0,
        index: int = 0,
        geometry: FieldGeometry = DEFAULT_GEOMETRY,
    ) -> None:
        self.config = config or TrialConfig()
        self.config.validate()
        self.geometry = geometry
        self.seed = seed
        self.index = index
        kick_ss, striker_ss, keeper_ss = np.random.SeedSequence(seed).spawn(3)
        self._kick_rng = np.random.default_rng(kick_ss)
        dt = self.config.control_dt
        self._sensors = {
            Role.STRIKER: Sensor(
                self.config.striker_sensing, dt, np.random.default_rng(striker_ss)
            ),
            Role.KEEPER: Sensor(self.config.keeper_sensing, dt, np.random.default_rng(keeper_ss)),
        }
        self.bodies = build_field(geometry)
        # the field dies with the trial (its pymunk objects are cycles: field.py)
        weakref.finalize(self, release_field, self.bodies).atexit = False
        self.bodies.space.on_collision(CT_BALL, CT_KEEPER, begin=_weakly(self._on_keeper_touch))
        self.bodies.space.on_collision(CT_BALL, CT_POST, begin=_weakly(self._on_post))
        b = self.bodies
        lim = self.config.limits
        self._hs = chipmunk.handle(b.striker)
        self._hk = chipmunk.handle(b.keeper)
        self._hb = chipmunk.handle(b.ball)
        self._space_step = chipmunk.stepper(b.space)
        self._walk = {Role.STRIKER: Walk(self._hs, lim, dt), Role.KEEPER: Walk(self._hk, lim, dt)}
        self._ws, self._wk = self._walk[Role.STRIKER], self._walk[Role.KEEPER]
        self._ss, self._ks = self._sensors[Role.STRIKER], self._sensors[Role.KEEPER]
        self._substep_dt = dt / self.config.physics_substeps
        self._substeps = range(self.config.physics_substeps)
        self.tick = 0
        self.t = 0.0
        self.referee = Referee(geometry, self.config)
        self.trace = Trace()
        self._obs_s: Observation | None = None  # this tick's observations, made once
        self._obs_k: Observation | None = None
        self._obs_tick = -1
        self._kick_contact_t: float | None = None
        self._kick_heading = 0.0
        self._striker_unfreeze_t: float | None = None
        self._kick_pressed = False
        self.dive_side = 0  # in the keeper's own frame: +1 its left, -1 its right
        self._dive_land_t: float | None = None
        self._pending: list[Event] = []
        s0, k0 = self._pose(self.bodies.striker), self._pose(self.bodies.keeper)
        self._row: tuple[Pose, Pose, Vec2, Vec2] = (
            s0,
            k0,
            Vec2(*geometry.penalty_mark),
            Vec2(0.0, 0.0),
        )
        self._line_x = geometry.keeper_line_x  # a computed property: read it once
        self.last_d_star: float | None = d_star(s0, k0, self._line_x)

    def set_scene(
        self,
        striker: Pose | None = None,
        keeper: Pose | None = None,
        ball: Vec2 | None = None,
        ball_velocity: Vec2 | None = None,
    ) -> None:
        """Move bodies to a chosen scene (an initializer for experiments and tests).

        Moved robots stand still; the next ``observation`` senses the new scene.
        """
        b = self.bodies
        for body, pose in ((b.striker, striker), (b.keeper, keeper)):
            if pose is not None:
                body.position = (pose.x, pose.y)
                body.angle = pose.theta
                body.velocity = (0.0, 0.0)
        for role, pose in ((Role.STRIKER, striker), (Role.KEEPER, keeper)):
            if pose is not None:
                self._walk[role].stop()
        if ball is not None:
            b.ball.position = (ball.x, ball.y)
        if ball_velocity is not None:
            b.ball.velocity = (ball_velocity.x, ball_velocity.y)
        bp, bv = b.ball.position, b.ball.velocity
        self._row = (
            self._pose(b.striker),
            self._pose(b.keeper),
            Vec2(bp.x, bp.y),
            Vec2(bv.x, bv.y),
        )
        self.last_d_star = d_star(self._row[0], self._row[1], self.geometry.keeper_line_x)
        self._obs_tick = -1

    # --- reading -----------------------------------------------------------------

    @staticmethod
    def _pose(body: pymunk.Body) -> Pose:
        return _pose_of(chipmunk.handle(body))

    def _poses(self) -> tuple[Pose, Pose]:
        return self._row[0], self._row[1]

    @property
    def outcome(self) -> Outcome | None:
        return self.referee.outcome

    @property
    def done(self) -> bool:
        return self.referee.outcome is not None

    def state(self) -> WorldState:
        s, k = self._poses()
        return WorldState(
            self.tick,
            self.t,
            s,
            k,
            self._row[2],
            self._row[3],
            self.referee.contact_t is not None,
            self.dive_side,
            self.last_d_star,
        )

    def observation(self, role: Role) -> Observation:
        """What ``role`` senses at the current tick; the same object however often asked."""
        if self._obs_tick != self.tick:
            self._observe_all()
        obs = self._obs_s if role is Role.STRIKER else self._obs_k
        assert obs is not None
        return obs

    def observations(self) -> tuple[Observation, Observation]:
        """Both robots' observations at the current tick: (striker's, keeper's)."""
        if self._obs_tick != self.tick:
            self._observe_all()
        so, ko = self._obs_s, self._obs_k
        assert so is not None and ko is not None
        return so, ko

    def _observe_all(self) -> None:
        s, k, ball, vel = self._row
        kicked = self.referee.contact_t is not None
        ss, ks = self._ss, self._ks
        ss.localise(s)
        ks.localise(k)
        tick, t = self.tick, self.t
        self._obs_s = ss.observe(tick, t, s, k, ks, ball, vel, kicked, self.dive_side != 0)
        self._obs_k = ks.observe(tick, t, k, s, ss, ball, vel, kicked, False)
        self._obs_tick = tick

    # --- contacts ----------------------------------------------------------------

    def _on_keeper_touch(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        if self.referee.contact_t is not None and not self.referee.keeper_touched:
            self.referee.keeper_touched = True
            self._pending.append(Event(self.tick, self.t, "keeper_touch", {}))

    def _on_post(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        if not self.referee.post_hit:
            self.referee.post_hit = True
            self._pending.append(Event(self.tick, self.t, "post", {}))

    # --- commands ----------------------------------------------------------------

    def _command_kick(self, pressed: bool) -> None:
        edge = pressed and not self._kick_pressed
        self._kick_pressed = pressed
        if not edge or self.referee.kick_command_t is not None:
            return
        g, kc = self.geometry, self.config.kick
        b = self.bodies.ball
        if not ball_in_reach(
            self.bodies.striker,
            (b.position.x, b.position.y),
            g.robot_radius,
            g.ball_radius,
            kc.reach,
            kc.half_width,
        ):
            self._pending.append(
                Event(self.tick, self.t, "kick_rejected", {"reason": "ball not in reach"})
            )
            return
        self.referee.kick_command_t = self.t
        self._kick_contact_t = self.t + kc.windup_s
        self._striker_unfreeze_t = self._kick_contact_t + KICK_FOLLOW_THROUGH_S
        self._walk[Role.STRIKER].frozen = True
        self._pending.append(Event(self.tick, self.t, "kick", {"contact_t": self._kick_contact_t}))

    def _command_dive(self, side: int) -> None:
        if side == 0 or self.dive_side != 0:
            return
        self.dive_side = side
        self._dive_land_t = self.t + self.config.dive.fall_s
        self._walk[Role.KEEPER].frozen = True
        self._pending.append(Event(self.tick, self.t, "dive", {"side": side}))

    def _strike_ball(self) -> None:
        kc = self.config.kick
        n = self._kick_rng.standard_normal(2)
        heading = self.bodies.striker.angle + kc.direction_noise * float(n[0])
        speed = max(0.0, kc.speed + kc.speed_noise * float(n[1]))
        self.bodies.ball.velocity = (speed * math.cos(heading), speed * math.sin(heading))
        self.referee.contact_t = self._kick_contact_t
        self._pending.append(
            Event(
                self.tick, self.t, "ball_struck", {"speed": speed, "heading": wrap_angle(heading)}
            )
        )

    # --- stepping ----------------------------------------------------------------

    def _timed_commands(self, now: float) -> None:
        """Kick contact, dive landing and the end of the kick motion, at substep time ``now``."""
        kick_t = self._kick_contact_t
        if kick_t is not None and self.referee.contact_t is None and now >= kick_t:
            self._strike_ball()
        if self._dive_land_t is not None and now >= self._dive_land_t:
            add_dive_leg(self.bodies, self.geometry, self.dive_side)
            self._dive_land_t = None
        if self._striker_unfreeze_t is not None and now >= self._striker_unfreeze_t:
            self._walk[Role.STRIKER].frozen = False
            self._striker_unfreeze_t = None

    def step(
        self, striker_action: Action = NEUTRAL, keeper_action: Action = NEUTRAL
    ) -> list[Event]:
        """Advance one control tick; returns the events of this tick (the outcome last)."""
        return self.advance(striker_action, keeper_action)[2]

    def advance(
        self, striker_action: Action, keeper_action: Action
    ) -> tuple[Action, Action, list[Event]]:
        """``step``, also returning the two actions as applied (after ``sanitize_action``).

        The striker's command (a kick) is applied before the keeper's (a dive).
        """
        referee = self.referee
        if referee.outcome is not None:
            raise TrialOver(f"trial {self.index} is over: {referee.outcome}")
        if self._obs_tick != self.tick:
            self._observe_all()
        sa, ka = sanitize_action(striker_action), sanitize_action(keeper_action)
        if sa.kick or self._kick_pressed:
            self._command_kick(sa.kick)
        if ka.dive:
            self._command_dive(ka.dive)
        cfg = self.config
        dt = cfg.control_dt
        tick_start = self.t
        row = self._row
        # The walk's velocity is set once per control tick: a walking engine
        # changes its step request at the control rate, not within a step.
        self._ws.drive(row[0][2], sa)
        self._wk.drive(row[1][2], ka)
        space_step = self._space_step
        h = self._substep_dt
        if (
            (self._kick_contact_t is not None and referee.contact_t is None)
            or self._dive_land_t is not None
            or self._striker_unfreeze_t is not None
        ):
            for i in self._substeps:
                self._timed_commands(tick_start + i * h)
                space_step(h)
        else:
            for _ in self._substeps:
                space_step(h)
        # Rolling friction: a constant deceleration, applied at the control rate.
        hb = self._hb
        v = get_velocity(hb)
        vx, vy = v.x, v.y
        sp = math.hypot(vx, vy)
        if sp > 0.0:
            f = max(0.0, sp - cfg.ball_deceleration * dt) / sp
            vx, vy, sp = vx * f, vy * f, sp * f
            set_velocity(hb, (vx, vy))
            set_angular_velocity(hb, 0.0)
        tick = self.tick
        self.tick = tick + 1
        self.t = self.tick * dt
        s, k = _pose_of(self._hs), _pose_of(self._hk)
        p = get_position(hb)
        bx, by = p.x, p.y
        # A row holds the state the tick's actions were applied to.
        so, ko = self._obs_s, self._obs_k
        assert so is not None and ko is not None
        self.trace.append(tick, tick_start, row, sa, ka, so, ko, self.last_d_star)
        self._row = (s, k, _new(Vec2, (bx, by)), _new(Vec2, (vx, vy)))
        self.last_d_star = d_star(s, k, self._line_x)
        outcome = referee.judge(self.t, bx, by, sp)
        if outcome is not None:
            detail: dict[str, object] = {"outcome": outcome.value, "reason": referee.reason}
            self._pending.append(Event(self.tick, self.t, "outcome", detail))
        events = self._pending
        if events:
            self._pending = []
            self.trace.events.extend(events)
            return sa, ka, events
        return sa, ka, []

    def concede(self, role: Role) -> list[Event]:
        """``role`` gives the trial up now (before the kick): the ``outcome`` event, or []
        if refused (an outcome given already, or the kick commanded). No physics step."""
        if self.referee.concede(role.value) is None:
            return []
        detail: dict[str, object] = {
            "outcome": Outcome.CONCEDED.value,
            "reason": self.referee.reason,
            "role": role.value,
        }
        event = Event(self.tick, self.t, "outcome", detail)
        self.trace.events.append(event)
        return [event]

    def result(self) -> TrialResult:
        if self.referee.outcome is None:
            raise RuntimeError("the trial has no outcome yet")
        final = self.last_d_star if self.last_d_star is not None else self._last_defined_d_star()
        return TrialResult(
            self.index, self.seed, self.referee.outcome, self.t, self.referee.kick_command_t, final
        )

    def _last_defined_d_star(self) -> float | None:
        col = self.trace.column("d_star")
        for v in reversed(col):
            if v is not None:
                return float(v)
        return None


def _pose_of(h: object) -> Pose:
    """The pose of the body behind chipmunk handle ``h``, theta in (-pi, pi]."""
    p = get_position(h)
    a = get_angle(h)
    return _new(Pose, (p.x, p.y, a if -_PI < a <= _PI else wrap_angle(a)))


def _weakly(
    method: Callable[[pymunk.Arbiter, pymunk.Space, object], None],
) -> Callable[[pymunk.Arbiter, pymunk.Space, object], None]:
    """A contact callback that does not keep its trial alive: with the bound method
    itself the space and the trial form a cycle, and a finished trial (its trace, some
    thousands of objects) waits for the cyclic collector instead of being freed at once."""
    ref = weakref.WeakMethod(method)

    def callback(arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        m = ref()
        if m is not None:
            m(arbiter, space, data)

    return callback
