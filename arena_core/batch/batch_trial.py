"""``TrialBatch``: many independent trials stepped together (the package's text)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from arena_core import chipmunk
from arena_core.batch import batch_loop, batch_physics
from arena_core.batch.batch_math import _BLOCK, _COLS, OBS_WIDTH, sanitize_actions
from arena_core.batch.batch_physics import (
    _body_memory,
    _step_c,
    physics_calls,
    physics_memory,
    pose_of,
    walk_drive,
)
from arena_core.batch.batch_referee import (
    d_star,
    d_star1,
    judge,
    keeper_touch,
    post_hit,
    trace_of,
    write_rows,
)
from arena_core.batch.batch_sensing import _Side, observation_of, observe
from arena_core.field import (
    CT_BALL,
    CT_KEEPER,
    CT_POST,
    FieldBodies,
    add_dive_leg,
    build_field,
    release_field,
)
from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry, wrap_angle
from arena_core.referee import Referee
from arena_core.robots import ball_in_reach
from arena_core.trace import WIDTH, Trace
from arena_core.trial import KICK_FOLLOW_THROUGH_S
from arena_core.types import (
    Event,
    Observation,
    TrialConfig,
    TrialResult,
)


@dataclass(slots=True)
class _Slot:
    """What one slot's trial keeps besides the batch's arrays (its rare paths' state)."""

    seed: int
    index: int
    bodies: FieldBodies
    kick_rng: np.random.Generator
    referee: Referee
    events: list[Event]
    annotations: list[tuple[int, str, dict[str, object]]]
    step: Callable[[float], None]
    hs: Any
    hk: Any
    hb: Any
    kick_contact_t: float | None = None
    striker_unfreeze_t: float | None = None
    dive_land_t: float | None = None
    dive_side: int = 0
    ptr: Any = None  # the space's C pointer, for cpSpaceStep
    ms: Any = None  # the bodies' memory (striker, keeper, ball), with BODY_LAYOUT
    mk: Any = None
    mb: Any = None


@dataclass(frozen=True, slots=True)
class BatchPlayed:
    """A trial the batch finished: its result and its trace (``None`` with keep_traces off)."""

    slot: int
    result: TrialResult
    trace: Trace | None


class TrialBatch:
    """``n`` slots of trials, stepped together (see the module's text)."""

    def __init__(
        self,
        n: int,
        config: TrialConfig | None = None,
        geometry: FieldGeometry = DEFAULT_GEOMETRY,
        keep_traces: bool = True,
    ) -> None:
        if not isinstance(n, int) or n < 1:
            raise ValueError(f"a batch has at least one slot, not {n!r}")
        self.n = n
        self.config = cfg = config or TrialConfig()
        cfg.validate()
        self.geometry = geometry
        self.keep_traces = keep_traces
        dt = self.dt = cfg.control_dt
        self._h = dt / cfg.physics_substeps
        self._substeps = cfg.physics_substeps
        self._line_x = geometry.keeper_line_x
        self._init_pose = (geometry.striker_start, geometry.keeper_start)
        ring = 1 + max(
            0 if s.full_visibility else round(s.opponent_delay_s / dt)
            for s in (cfg.striker_sensing, cfg.keeper_sensing)
        )
        self._sides = (
            _Side(n, cfg.striker_sensing, dt),
            _Side(n, cfg.keeper_sensing, dt),
        )
        lim = cfg.limits
        self._fwd, self._back, self._side, self._turn = (
            lim.forward,
            lim.backward,
            lim.sideways,
            lim.turn,
        )
        self._dv = lim.accel * dt
        self._dw = lim.turn_accel * dt
        self._accel = np.array([self._dv, self._dv, self._dw])
        self._scale = np.empty((n, 2, 3))
        self._scale[:, :, 1] = lim.sideways
        self._scale[:, :, 2] = lim.turn
        self._decel = cfg.ball_deceleration * dt
        # referee lines, as Referee reads them
        g = geometry
        self._goal_x = g.goal_line_x
        self._ref_line = g.goal_line_x + g.ball_radius
        self._half_goal = g.half_goal
        self._half_width = g.field_width / 2.0
        self._back_x = -g.field_length / 2.0
        self._far = g.goal_line_x + g.goal_depth + 0.5
        self.slots: list[_Slot | None] = [None] * n
        self.active = np.zeros(n, dtype=bool)
        self.tick = np.zeros(n, dtype=np.int64)
        # the row the next actions apply to: striker x y theta, keeper x y theta, ball x y vx vy
        self.state = np.zeros((n, 10))
        self.last_d_star = np.full(n, np.nan)
        self._defined = np.full(n, np.nan)  # the last defined d* of the rows written so far
        self.walk = np.zeros((n, 2, 3))  # striker's, keeper's vx vy w (own frames)
        self.frozen = np.zeros((n, 2), dtype=bool)
        self.kick_pressed = np.zeros(n, dtype=bool)
        self.kick_commanded = np.zeros(n, dtype=bool)
        self.contact_t = np.full(n, np.nan)
        self.dived = np.zeros(n, dtype=bool)
        self.timed = np.zeros(n, dtype=bool)  # a timed command pending: per-substep path
        self._due = np.full(n, math.inf)  # when the next timed command acts (_refresh_due)
        self._obs2 = np.zeros((n, 2, OBS_WIDTH))  # both sides' observations
        self.obs = (self._obs2[:, 0], self._obs2[:, 1])
        self._rows_n = np.arange(n)
        self._blocks = np.zeros((n, 2, _BLOCK, _COLS))
        self._ring = ring
        self._est = np.zeros((n, 2, ring, 3))  # own pose estimates, [tick % ring]
        self._delays = np.array([side.delay_ticks for side in self._sides])
        self._other = np.array([1, 0])
        self._exact_sides = [i for i, side in enumerate(self._sides) if side.exact]
        self._obs_tick = np.full(n, -1, dtype=np.int64)
        self._rows = np.zeros((n, 256, WIDTH)) if keep_traces else np.zeros((n, 0, WIDTH))
        self._row = np.zeros((n, WIDTH))
        # the loop over the slots: compiled (batch_loop) or Python's
        self.dirty = np.ones(n, dtype=bool)  # step through pymunk (after the set-up, a leg)
        layout = batch_physics.BODY_LAYOUT
        self.compiled = batch_loop.compiled(layout)
        self._space_at = np.zeros(n, dtype=np.int64)  # the C addresses, for the compiled loop
        self._body_at = np.zeros((n, 3), dtype=np.int64)
        self._byte_layout = np.array([8 * i for i in layout or (0, 0, 0, 0)], dtype=np.int64)

    # --- slots ------------------------------------------------------------------------

    def free_slots(self) -> list[int]:
        return np.flatnonzero(~self.active).tolist()

    def start(self, slot: int, seed: int, index: int = 0) -> None:
        """Begin trial ``index`` with ``seed`` in the free ``slot`` (PenaltyTrial's set-up)."""
        if self.active[slot]:
            raise ValueError(f"slot {slot} is playing a trial")
        kick_ss, striker_ss, keeper_ss = np.random.SeedSequence(seed).spawn(3)
        bodies = build_field(self.geometry)
        referee = Referee(self.geometry, self.config)
        s = _Slot(
            seed,
            index,
            bodies,
            np.random.default_rng(kick_ss),
            referee,
            [],
            [],
            chipmunk.stepper(bodies.space),
            chipmunk.handle(bodies.striker),
            chipmunk.handle(bodies.keeper),
            chipmunk.handle(bodies.ball),
        )
        s.ptr = bodies.space._space if _step_c is not None else None
        s.ms, s.mk, s.mb = (_body_memory(b) for b in (bodies.striker, bodies.keeper, bodies.ball))
        self.dirty[slot] = True
        bodies.space.on_collision(CT_BALL, CT_KEEPER, begin=keeper_touch(self, slot))
        bodies.space.on_collision(CT_BALL, CT_POST, begin=post_hit(self, slot))
        self.slots[slot] = s
        if self.compiled:
            batch_loop.addresses(self, slot)
        self._sides[0].start(slot, np.random.default_rng(striker_ss))
        self._sides[1].start(slot, np.random.default_rng(keeper_ss))
        sp, kp = pose_of(s.hs), pose_of(s.hk)
        mx, my = self.geometry.penalty_mark
        self.state[slot] = (*sp, *kp, mx, my, 0.0, 0.0)
        self.last_d_star[slot] = d_star1(sp, kp, self._line_x)
        self._defined[slot] = np.nan
        self.active[slot] = True
        self.tick[slot] = 0
        self.walk[slot] = 0.0
        self.frozen[slot] = False
        self.kick_pressed[slot] = False
        self.kick_commanded[slot] = False
        self.contact_t[slot] = np.nan
        self.dived[slot] = False
        self.timed[slot] = False
        self._due[slot] = math.inf
        self._obs_tick[slot] = -1

    def annotate(self, slot: int, notes: Sequence[tuple[int, str, dict[str, object]]]) -> None:
        """Record annotations in ``slot``'s trace (as ``play_tick`` does for a player's)."""
        s = self.slots[slot]
        if s is None:
            raise ValueError(f"slot {slot} has no trial")
        s.annotations.extend(notes)

    # --- sensing ------------------------------------------------------------------------

    def observations(self) -> tuple[np.ndarray, np.ndarray]:
        """Both sides' (n, 13) observation vectors at each slot's current tick.

        Rows of free slots hold whatever they held. The arrays are the batch's own,
        overwritten by the next tick: copy what must be kept.
        """
        stale = self.active & (self._obs_tick != self.tick)
        if stale.any():
            observe(self, stale)
        return self.obs

    def observation(self, slot: int, side: int) -> Observation:
        """``slot``'s observation of this tick as the scalar core's ``Observation``
        (side 0 the striker's, 1 the keeper's), for an agent without a batched form."""
        return observation_of(self, slot, side)

    # --- stepping -----------------------------------------------------------------------

    def step(self, striker_actions: np.ndarray, keeper_actions: np.ndarray) -> list[BatchPlayed]:
        """One control tick of every active slot; returns the trials that ended.

        ``striker_actions``, ``keeper_actions``: (n, 5) arrays (rows of free slots are
        ignored). The striker's command is applied before the keeper's, as in
        ``PenaltyTrial.advance``.
        """
        active = self.active
        idx = np.flatnonzero(active)
        m = idx.size
        if m == 0:
            return []
        n = self.n
        sel: Any = slice(None) if m == n else idx
        self.observations()
        both = sanitize_actions(np.concatenate((striker_actions, keeper_actions)))
        sa, ka = both[:n], both[n:]
        ticks = self.tick.copy()
        t0 = ticks * self.dt
        # the commands: a kick on the press's edge, a dive; rare, per slot as the core does
        press = (sa[:, 3] != 0.0) & active
        edge = press & ~self.kick_pressed & ~self.kick_commanded
        self.kick_pressed = press
        if edge.any():
            for slot in np.flatnonzero(edge).tolist():
                self._command_kick(slot, float(t0[slot]), int(ticks[slot]))
        dive = (ka[:, 4] != 0.0) & ~self.dived & active
        if dive.any():
            for slot in np.flatnonzero(dive).tolist():
                self._command_dive(slot, int(ka[slot, 4]), float(t0[slot]), int(ticks[slot]))
        # the walk model of both robots at once (robots.Walk.drive), on each slot's row
        st = self.state.copy()
        vel_x, vel_y, w, set_w = walk_drive(self, st[:, 2::3][:, :2], np.stack((sa, ka), axis=1))
        # physics, per slot: the velocities, the substeps, the ball's rolling friction
        if self.compiled:
            new = batch_loop.physics_compiled(self, idx, vel_x, vel_y, w, set_w, t0)
        else:
            timed = self.timed.tolist()
            out: list[float] = []
            extend = out.extend
            vxl, vyl, wl, swl = vel_x.tolist(), vel_y.tolist(), w.tolist(), set_w.tolist()
            if batch_physics.BODY_LAYOUT is not None:
                physics_memory(self, idx, vxl, vyl, wl, swl, timed, t0, extend)
            else:
                physics_calls(self, idx, vxl, vyl, wl, swl, timed, t0, extend)
            new = np.array(out).reshape(m, 11)
        # the trace row: the state the actions were applied to
        if self.keep_traces:
            write_rows(self, idx, sel, ticks, t0, st, sa, ka)
        self.tick += active
        self.state[sel] = new[:, :10]
        prev = self.last_d_star[sel]
        self._defined[sel] = np.where(np.isnan(prev), self._defined[sel], prev)
        self.last_d_star[sel] = d_star(new[:, 0:3], new[:, 3:6], self._line_x)
        return judge(self, idx, (ticks[sel] + 1) * self.dt, new[:, 6], new[:, 7], new[:, 10])

    def _finish(self, slot: int, s: _Slot, t: float) -> BatchPlayed:
        ticks = int(self.tick[slot])
        trace = trace_of(self._rows[slot, :ticks], s) if self.keep_traces else None
        # PenaltyTrial.result: the last d*, else the last defined one of the trace's rows
        last = float(self.last_d_star[slot])
        if math.isnan(last):
            last = float(self._defined[slot])
        final = None if math.isnan(last) else last
        outcome = s.referee.outcome
        assert outcome is not None
        result = TrialResult(s.index, s.seed, outcome, t, s.referee.kick_command_t, final)
        self.discard(slot)
        return BatchPlayed(slot, result, trace)

    def discard(self, slot: int) -> None:
        """Free ``slot`` (its trial, if one is playing, is dropped without a result)."""
        s = self.slots[slot]
        if s is not None:
            s.ms = s.mk = s.mb = None  # views of memory that release_field lets go
            self._space_at[slot] = 0
            self._body_at[slot] = 0
            release_field(s.bodies)
        self.slots[slot] = None
        self.active[slot] = False

    # --- the rare paths: the scalar core's code, per slot -----------------------------------

    def _command_kick(self, slot: int, t: float, tick: int) -> None:
        s = self.slots[slot]
        assert s is not None
        g, kc = self.geometry, self.config.kick
        b = s.bodies.ball
        if not ball_in_reach(
            s.bodies.striker,
            (b.position.x, b.position.y),
            g.robot_radius,
            g.ball_radius,
            kc.reach,
            kc.half_width,
        ):
            s.events.append(Event(tick, t, "kick_rejected", {"reason": "ball not in reach"}))
            return
        s.referee.kick_command_t = t
        self.kick_commanded[slot] = True
        s.kick_contact_t = t + kc.windup_s
        s.striker_unfreeze_t = s.kick_contact_t + KICK_FOLLOW_THROUGH_S
        self.frozen[slot, 0] = True
        self.timed[slot] = True
        self._refresh_due(slot, s)
        s.events.append(Event(tick, t, "kick", {"contact_t": s.kick_contact_t}))

    def _command_dive(self, slot: int, side: int, t: float, tick: int) -> None:
        s = self.slots[slot]
        assert s is not None
        s.dive_side = side
        self.dived[slot] = True
        s.dive_land_t = t + self.config.dive.fall_s
        self.frozen[slot, 1] = True
        self.timed[slot] = True
        self._refresh_due(slot, s)
        s.events.append(Event(tick, t, "dive", {"side": side}))

    def _timed_commands(self, slot: int, s: _Slot, now: float) -> None:
        """``PenaltyTrial._timed_commands`` for one slot at substep time ``now``."""
        kick_t = s.kick_contact_t
        if kick_t is not None and s.referee.contact_t is None and now >= kick_t:
            self._strike_ball(slot, s)
        if s.dive_land_t is not None and now >= s.dive_land_t:
            add_dive_leg(s.bodies, self.geometry, s.dive_side)
            s.dive_land_t = None
        if s.striker_unfreeze_t is not None and now >= s.striker_unfreeze_t:
            self.frozen[slot, 0] = False
            s.striker_unfreeze_t = None
        self.timed[slot] = (
            (s.kick_contact_t is not None and s.referee.contact_t is None)
            or s.dive_land_t is not None
            or s.striker_unfreeze_t is not None
        )
        self._refresh_due(slot, s)

    def _refresh_due(self, slot: int, s: _Slot) -> None:
        """The earliest time at which ``_timed_commands`` acts (its three tests), for the
        compiled loop, which leaves a tick to Python only when one falls due in it."""
        times = [math.inf]
        if s.kick_contact_t is not None and s.referee.contact_t is None:
            times.append(s.kick_contact_t)
        if s.dive_land_t is not None:
            times.append(s.dive_land_t)
        if s.striker_unfreeze_t is not None:
            times.append(s.striker_unfreeze_t)
        self._due[slot] = min(times)

    def _strike_ball(self, slot: int, s: _Slot) -> None:
        kc = self.config.kick
        n = s.kick_rng.standard_normal(2)
        heading = s.bodies.striker.angle + kc.direction_noise * float(n[0])
        speed = max(0.0, kc.speed + kc.speed_noise * float(n[1]))
        s.bodies.ball.velocity = (speed * math.cos(heading), speed * math.sin(heading))
        s.referee.contact_t = s.kick_contact_t
        assert s.kick_contact_t is not None
        self.contact_t[slot] = s.kick_contact_t
        tick = int(self.tick[slot])
        s.events.append(
            Event(
                tick,
                tick * self.dt,
                "ball_struck",
                {"speed": speed, "heading": wrap_angle(heading)},
            )
        )
