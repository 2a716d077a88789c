"""Many independent trials stepped together: ``TrialBatch``, the batched core.

``TrialBatch(n, config)`` holds ``n`` slots; each slot plays one trial at a time
(``start(slot, seed, index)``), with its own seed, sensing noise, referee, events
and trace, and every trial's trace is bit-identical to ``PenaltyTrial``'s for the
same seed and actions (``PenaltyTrial`` stays the reference: tests/core/test_batch*.py
compare them row for row). A control tick of the whole batch:

  1. ``observations()``: the (n, 13) observation vectors of both sides
     (``agents.policy``'s layout, not clipped): the sensing model of ``sensing.py``
     done once for all the slots in numpy;
  2. ``step(striker_actions, keeper_actions)``: (n, 5) arrays ``[dx, dy, dtheta,
     kick, dive]``, sanitised as ``sanitize_action`` does; the walk model, the ball's
     rolling friction, d*, the referee's judgement and the trace row are array
     operations across the slots; what happens once a trial (a kick command, its
     contact, a dive) runs per slot with the scalar core's own code;
  3. the slots whose trials ended are returned; ``played(slot)`` gives the trial's
     ``TrialResult`` and ``Trace``, and the slot is free for ``start`` again.

Physics: one pymunk space per trial, as ``PenaltyTrial`` builds it (``field.py``),
stepped one after the other. Many fields in one space is cheaper to step, but a
field moved away from the origin computes in other floating-point numbers, and
fields on top of each other make every shape a candidate pair of every other
field's; neither is exact (docs/game.md, "Batched trials").

Exactness: numpy's ``sin``, ``cos``, ``tan`` and ``arctan2`` are the C library's on
this build and equal ``math``'s; this module checks that once on import
(``NUMPY_TRIG_EXACT``) and maps ``math``'s functions over the values otherwise.
``hypot`` is always ``math.hypot`` (CPython's own algorithm, not the C library's).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pymunk
from scipy.signal import lfilter

from arena_core import chipmunk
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
from arena_core.rollout import PlayedTrial, agent_seed, trial_seed
from arena_core.trace import WIDTH, Trace
from arena_core.trial import KICK_FOLLOW_THROUGH_S
from arena_core.types import (
    Event,
    Observation,
    Outcome,
    Pose,
    Role,
    SensingConfig,
    TrialConfig,
    TrialResult,
    Vec2,
    plain_annotation,
    sanitize_action,
)

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_BLOCK = 64  # ticks of sensing noise drawn at once (sensing.py)
_WHITE = 7
_COLS = _WHITE + 3
_MIN_COS = 1e-6  # metrics.d_star
OBS_WIDTH = 13
ACTION_WIDTH = 5
_OUTCOMES = tuple(Outcome)
_hypot = math.hypot
get_position = chipmunk.get_position
get_angle = chipmunk.get_angle
get_velocity = chipmunk.get_velocity
set_velocity = chipmunk.set_velocity
set_angular_velocity = chipmunk.set_angular_velocity


def _numpy_trig_is_exact() -> bool:
    """Whether numpy's float64 trigonometry gives ``math``'s values (the same libm)."""
    x = np.random.default_rng(1).uniform(-8.0, 8.0, 4096)
    y = np.random.default_rng(2).uniform(-8.0, 8.0, 4096)
    xs, ys = x.tolist(), y.tolist()
    pairs: list[tuple[Any, Callable[[float], float]]] = [
        (np.sin, math.sin),
        (np.cos, math.cos),
        (np.tan, math.tan),
    ]
    for f, g in pairs:
        if f(x).tolist() != [g(v) for v in xs]:
            return False
    return bool(
        np.arctan2(y, x).tolist() == [math.atan2(a, b) for a, b in zip(ys, xs, strict=True)]
    )


NUMPY_TRIG_EXACT = _numpy_trig_is_exact()


def _mapped(f: Callable[..., float]) -> Callable[..., np.ndarray]:
    def g(*arrays: np.ndarray) -> np.ndarray:
        return np.array(list(map(f, *(a.tolist() for a in arrays))), dtype=np.float64)

    return g


if NUMPY_TRIG_EXACT:
    sin: Callable[..., np.ndarray] = np.sin
    cos: Callable[..., np.ndarray] = np.cos
    tan: Callable[..., np.ndarray] = np.tan
    atan2: Callable[..., np.ndarray] = np.arctan2
else:  # pragma: no cover - a numpy with its own trigonometry (SVML on AVX-512)
    sin, cos, tan, atan2 = (
        _mapped(math.sin),
        _mapped(math.cos),
        _mapped(math.tan),
        _mapped(math.atan2),
    )
hypot = _mapped(math.hypot)


def _body_layout() -> tuple[int, int, int, int] | None:
    """Where a cpBody keeps, in doubles: the velocity, the angle, the angular velocity and
    the position as ``cpBodyGetPosition`` reads it (the body's transform); None if the
    pinned pymunk's layout is not the one found here (then every read goes through
    ``arena_core.chipmunk``). Written as ``cpBodySetVelocity`` does but for the wake-up,
    which a space that never sleeps (ours) does not need."""
    if not chipmunk.FAST:
        return None
    try:
        from pymunk._chipmunk import ffi, lib

        body = pymunk.Body(5.2, float("inf"))
        body.position = (1.25, 2.5)
        body.velocity = (3.75, 4.125)
        body.angle = 0.3125
        body.angular_velocity = 0.6875
        m = memoryview(ffi.buffer(ffi.cast("char *", body._body), _BODY_BYTES)).cast("d")
        found: list[Any] = m.tolist()
        v, a, w = found.index(3.75), found.index(0.3125), found.index(0.6875)
        m[v], m[v + 1], m[a], m[w] = -0.5, 0.75, 0.125, -0.25
        got = lib.cpBodyGetVelocity(body._body)
        if (got.x, got.y, lib.cpBodyGetAngle(body._body)) != (-0.5, 0.75, 0.125):
            return None
        if lib.cpBodyGetAngularVelocity(body._body) != -0.25:
            return None
        values = m.tolist()
        for p in range(len(values) - 1, 0, -1):  # the transform's tx, ty come last
            if values[p - 1 : p + 1] == [1.25, 2.5]:
                m[p - 1], m[p] = 9.5, -8.5
                q = lib.cpBodyGetPosition(body._body)
                return (v, a, w, p - 1) if (q.x, q.y) == (9.5, -8.5) else None
    except (ImportError, AttributeError, ValueError, TypeError):  # pragma: no cover
        return None
    return None  # pragma: no cover


_BODY_BYTES = 8 * 24
BODY_LAYOUT = _body_layout()


def _body_memory(body: pymunk.Body) -> Any:
    """The body's C struct as doubles (``BODY_LAYOUT``'s offsets), or None."""
    if BODY_LAYOUT is None:
        return None
    from pymunk._chipmunk import ffi

    return memoryview(ffi.buffer(ffi.cast("char *", body._body), _BODY_BYTES)).cast("d")


_step_c: Any = chipmunk._lib.cpSpaceStep if chipmunk.FAST else None


def wrap(a: np.ndarray) -> np.ndarray:
    """``geometry.wrap_angle`` of each value: the same operations."""
    w = np.fmod(a + _PI, _TWO_PI)
    w = np.where(w <= 0.0, w + _TWO_PI, w)
    return w - _PI


def clip1(v: np.ndarray) -> np.ndarray:
    """The agents' ``_clip`` of each value (NaN gives 1.0, as there)."""
    m = np.where(v < 1.0, v, 1.0)
    return np.where(m > -1.0, m, -1.0)


def sanitize_actions(a: np.ndarray) -> np.ndarray:
    """``sanitize_action`` of each row of an (m, 5) array, as floats: dx, dy, dtheta in
    [-1, 1] (non-finite 0), kick 1.0 or 0.0 (any non-zero presses, NaN too, as ``bool``),
    dive -1.0, 0.0 or 1.0 (anything else 0)."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != ACTION_WIDTH:
        raise ValueError(f"actions must be an (n, {ACTION_WIDTH}) array, not {a.shape}")
    out = np.empty_like(a)
    v = a[:, :3]
    v = np.where(np.isfinite(v), v, 0.0)
    out[:, :3] = np.where(v < -1.0, -1.0, np.where(v > 1.0, 1.0, v))
    out[:, 3] = a[:, 3] != 0.0
    d = a[:, 4]
    out[:, 4] = np.where((d == 1.0) | (d == -1.0), d, 0.0) + 0.0  # -0.0 -> 0.0
    return out


def noise_block(
    rng: np.random.Generator,
    state: np.ndarray | None,
    a: float,
    sigma: np.ndarray,
    white_scale: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``Sensor._draw_block``: the next (64, 10) block of noise and the AR(1) state after it."""
    n = rng.standard_normal((_BLOCK, _COLS))
    white = n[:, :_WHITE] * white_scale
    b = math.sqrt(1.0 - a * a)
    if state is None:
        state = n[0, _WHITE:] * sigma
        drive = n[1:, _WHITE:] * (b * sigma)
        tail, _ = lfilter([1.0], [1.0, -a], drive, axis=0, zi=(a * state)[None, :])
        err = np.vstack([state[None, :], tail])
    else:
        drive = n[:, _WHITE:] * (b * sigma)
        err, _ = lfilter([1.0], [1.0, -a], drive, axis=0, zi=(a * state)[None, :])
    return np.hstack([white, err]), err[-1]


class _Side:
    """One side's sensing: its settings, and each slot's generator and AR(1) state."""

    def __init__(self, n: int, cfg: SensingConfig, dt: float) -> None:
        self.exact = cfg.full_visibility
        self.delay_ticks = 0 if cfg.full_visibility else round(cfg.opponent_delay_s / dt)
        self.delay_s = self.delay_ticks * dt
        self.a = math.exp(-dt / cfg.localisation_tau_s)
        self.sigma = np.array([cfg.own_pose_noise, cfg.own_pose_noise, cfg.own_heading_noise])
        self.white_scale = np.array(
            [cfg.opponent_pose_noise] * 2
            + [cfg.opponent_heading_noise]
            + [cfg.ball_noise] * 2
            + [cfg.ball_velocity_noise] * 2
        )
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.states: list[np.ndarray | None] = [None] * n

    def start(self, slot: int, rng: np.random.Generator) -> None:
        self.rngs[slot] = rng
        self.states[slot] = None

    def draw(self, slot: int) -> np.ndarray:
        """The slot's next block of noise."""
        rng = self.rngs[slot]
        assert rng is not None
        block, self.states[slot] = noise_block(
            rng, self.states[slot], self.a, self.sigma, self.white_scale
        )
        return block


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
    dirty: bool = True  # step through pymunk (bodies to check after the set-up, a leg added)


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
        bodies.space.on_collision(CT_BALL, CT_KEEPER, begin=self._keeper_touch(slot))
        bodies.space.on_collision(CT_BALL, CT_POST, begin=self._post(slot))
        self.slots[slot] = s
        self._sides[0].start(slot, np.random.default_rng(striker_ss))
        self._sides[1].start(slot, np.random.default_rng(keeper_ss))
        sp, kp = _pose_of(s.hs), _pose_of(s.hk)
        mx, my = self.geometry.penalty_mark
        self.state[slot] = (*sp, *kp, mx, my, 0.0, 0.0)
        self.last_d_star[slot] = _d_star1(sp, kp, self._line_x)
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
        self._obs_tick[slot] = -1

    def _keeper_touch(self, slot: int) -> Callable[..., None]:
        def on_touch(arbiter: object, space: object, data: object) -> None:
            s = self.slots[slot]
            if s is None:
                return
            r = s.referee
            if r.contact_t is not None and not r.keeper_touched:
                r.keeper_touched = True
                tick = int(self.tick[slot])
                s.events.append(Event(tick, tick * self.dt, "keeper_touch", {}))

        return on_touch

    def _post(self, slot: int) -> Callable[..., None]:
        def on_post(arbiter: object, space: object, data: object) -> None:
            s = self.slots[slot]
            if s is None:
                return
            if not s.referee.post_hit:
                s.referee.post_hit = True
                tick = int(self.tick[slot])
                s.events.append(Event(tick, tick * self.dt, "post", {}))

        return on_post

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
            self._observe(stale)
        return self.obs

    def observation(self, slot: int, side: int) -> Observation:
        """``slot``'s observation of this tick as the scalar core's ``Observation``
        (side 0 the striker's, 1 the keeper's), for an agent without a batched form."""
        self.observations()
        v = self.obs[side][slot].tolist()
        sense = self._sides[side]
        exact = sense.exact
        t = float(v[12])
        tick = int(self.tick[slot])
        return Observation(
            tick,
            t,
            Pose(v[0], v[1], v[2]),
            Pose(v[3], v[4], v[5]),
            Vec2(v[6], v[7]),
            Vec2(v[8], v[9]),
            v[10] != 0.0,
            v[11] != 0.0,
            0.0 if exact else sense.delay_s,
        )

    def _observe(self, stale: np.ndarray) -> None:
        """Sense every slot at its tick, both sides at once (free slots' rows are junk);
        the ``stale`` slots (active, not sensed at this tick yet) draw their next block
        where one begins, as ``Sensor.localise`` does."""
        ticks = self.tick
        j = ticks % _BLOCK
        st = self.state
        n = self.n
        rows_n = self._rows_n
        blocks = self._blocks
        for slot in np.flatnonzero(stale & (j == 0)).tolist():
            for side_i, sense in enumerate(self._sides):
                blocks[slot, side_i] = sense.draw(slot)
        own = st[:, :6].reshape(n, 2, 3)  # each side's true pose
        nz = blocks[rows_n, :, j]  # (n, 2, 10): this tick's noise of each side
        e = np.empty((n, 2, 3))
        e[:, :, :2] = own[:, :, :2] + nz[:, :, 7:9]
        a = own[:, :, 2] + nz[:, :, 9]
        e[:, :, 2] = np.where((a > -_PI) & (a <= _PI), a, wrap(a))
        exact = self._exact_sides
        for side_i in exact:
            e[:, side_i] = own[:, side_i]
        self._est[rows_n, :, ticks % self._ring] = e
        k = np.maximum(ticks[:, None] - self._delays, 0) % self._ring
        opp = self._est[rows_n[:, None], self._other, k]  # (n, 2, 3): the other's estimate
        obs = self._obs2
        obs[:, :, 0:3] = e
        obs[:, :, 3:5] = opp[:, :, :2] + nz[:, :, 0:2]
        a = np.fmod(opp[:, :, 2] + nz[:, :, 2] + _PI, _TWO_PI)
        obs[:, :, 5] = np.where(a <= 0.0, a + _TWO_PI, a) - _PI
        obs[:, :, 6:10] = st[:, None, 6:10] + nz[:, :, 3:7]
        for side_i in exact:
            other = 1 - side_i
            obs[:, side_i, 0:3] = own[:, side_i]
            obs[:, side_i, 3:6] = own[:, other]
            obs[:, side_i, 6:10] = st[:, 6:10]
        obs[:, :, 10] = (~np.isnan(self.contact_t))[:, None]
        obs[:, 0, 11] = self.dived
        obs[:, :, 12] = (ticks * self.dt)[:, None]
        self._obs_tick = np.where(self.active, ticks, self._obs_tick)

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
        vel_x, vel_y, w, set_w = self._drive(st[:, 2::3][:, :2], np.stack((sa, ka), axis=1))
        # physics, per slot: the velocities, the substeps, the ball's rolling friction
        timed = self.timed.tolist()
        out: list[float] = []
        extend = out.extend
        vxl, vyl, wl, swl = vel_x.tolist(), vel_y.tolist(), w.tolist(), set_w.tolist()
        if BODY_LAYOUT is not None:
            self._physics_memory(idx, vxl, vyl, wl, swl, timed, t0, extend)
        else:
            self._physics_calls(idx, vxl, vyl, wl, swl, timed, t0, extend)
        new = np.array(out).reshape(m, 11)
        # the trace row: the state the actions were applied to
        if self.keep_traces:
            self._write_rows(idx, sel, ticks, t0, st, sa, ka)
        self.tick += active
        self.state[sel] = new[:, :10]
        prev = self.last_d_star[sel]
        self._defined[sel] = np.where(np.isnan(prev), self._defined[sel], prev)
        self.last_d_star[sel] = _d_star(new[:, 0:3], new[:, 3:6], self._line_x)
        return self._judge(idx, (ticks[sel] + 1) * self.dt, new[:, 6], new[:, 7], new[:, 10])

    def _physics_memory(
        self,
        idx: np.ndarray,
        vxl: list[list[float]],
        vyl: list[list[float]],
        wl: list[list[float]],
        swl: list[list[bool]],
        timed: list[bool],
        t0: np.ndarray,
        extend: Callable[[tuple[float, ...]], None],
    ) -> None:
        """``_physics_calls`` with the bodies read and written in their memory."""
        assert BODY_LAYOUT is not None
        V, A, W, P = BODY_LAYOUT
        V1, P1 = V + 1, P + 1
        h = self._h
        nsub = self._substeps
        decel = self._decel
        step_c = _step_c
        slots = self.slots
        for slot in idx.tolist():
            s = slots[slot]
            assert s is not None
            ms, mk, mb = s.ms, s.mk, s.mb
            vx, vy, sw = vxl[slot], vyl[slot], swl[slot]
            if sw[0]:
                ms[W] = wl[slot][0]
            ms[V] = vx[0]
            ms[V1] = vy[0]
            if sw[1]:
                mk[W] = wl[slot][1]
            mk[V] = vx[1]
            mk[V1] = vy[1]
            if timed[slot]:
                start = float(t0[slot])
                step = s.step
                for k in range(nsub):
                    self._timed_commands(slot, s, start + k * h)
                    step(h)
                s.dirty = True
            elif s.dirty:
                step = s.step
                for _ in range(nsub):
                    step(h)
                s.dirty = False
            else:
                ptr = s.ptr
                for _ in range(nsub):
                    step_c(ptr, h)
            bvx = mb[V]
            bvy = mb[V1]
            sp = _hypot(bvx, bvy)
            if sp > 0.0:
                f = max(0.0, sp - decel) / sp
                bvx, bvy, sp = bvx * f, bvy * f, sp * f
                mb[V] = bvx
                mb[V1] = bvy
                mb[W] = 0.0
            a = ms[A]
            b = mk[A]
            extend(
                (
                    ms[P],
                    ms[P1],
                    a if -_PI < a <= _PI else wrap_angle(a),
                    mk[P],
                    mk[P1],
                    b if -_PI < b <= _PI else wrap_angle(b),
                    mb[P],
                    mb[P1],
                    bvx,
                    bvy,
                    sp,
                )
            )

    def _physics_calls(
        self,
        idx: np.ndarray,
        vxl: list[list[float]],
        vyl: list[list[float]],
        wl: list[list[float]],
        swl: list[list[bool]],
        timed: list[bool],
        t0: np.ndarray,
        extend: Callable[[tuple[float, ...]], None],
    ) -> None:
        """Per slot: the robots' velocities, the substeps, the ball's rolling friction,
        the new state (through ``arena_core.chipmunk``'s calls)."""
        h = self._h
        nsub = self._substeps
        decel = self._decel
        step_c = _step_c
        slots = self.slots
        for slot in idx.tolist():
            s = slots[slot]
            assert s is not None
            hs, hk, hb = s.hs, s.hk, s.hb
            vx, vy, sw = vxl[slot], vyl[slot], swl[slot]
            if sw[0]:
                set_angular_velocity(hs, wl[slot][0])
            set_velocity(hs, (vx[0], vy[0]))
            if sw[1]:
                set_angular_velocity(hk, wl[slot][1])
            set_velocity(hk, (vx[1], vy[1]))
            if timed[slot]:
                start = float(t0[slot])
                step = s.step
                for k in range(nsub):
                    self._timed_commands(slot, s, start + k * h)
                    step(h)
                s.dirty = True  # a leg may have been added: next tick through pymunk again
            elif s.dirty or step_c is None:
                step = s.step
                for _ in range(nsub):
                    step(h)
                s.dirty = False
            else:
                ptr = s.ptr
                for _ in range(nsub):
                    step_c(ptr, h)
            bv = get_velocity(hb)
            bvx, bvy = bv.x, bv.y
            sp = _hypot(bvx, bvy)
            if sp > 0.0:
                f = max(0.0, sp - decel) / sp
                bvx, bvy, sp = bvx * f, bvy * f, sp * f
                set_velocity(hb, (bvx, bvy))
                set_angular_velocity(hb, 0.0)
            p = get_position(hs)
            a = get_angle(hs)
            q = get_position(hk)
            b = get_angle(hk)
            bp = get_position(hb)
            extend(
                (
                    p.x,
                    p.y,
                    a if -_PI < a <= _PI else wrap_angle(a),
                    q.x,
                    q.y,
                    b if -_PI < b <= _PI else wrap_angle(b),
                    bp.x,
                    bp.y,
                    bvx,
                    bvy,
                    sp,
                )
            )

    def _drive(
        self, heading: np.ndarray, a: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``Walk.drive`` of both robots of every slot: ``heading`` (n, 2), ``a`` (n, 2, 5).

        Returns the field-frame velocities x and y, the turn rates and where the turn
        rate is written (as ``Walk.drive`` writes it), each (n, 2)."""
        dx, dy, dth = a[:, :, 0], a[:, :, 1], a[:, :, 2]
        scale = self._scale
        scale[:, :, 0] = np.where(dx >= 0.0, self._fwd, self._back)
        target = a[:, :, :3] * scale  # dx * (forward or backward), dy * sideways, dth * turn
        n = dx * dx + dy * dy + dth * dth
        big = n > 1.0
        if big.any():
            rr = 1.0 / np.sqrt(np.where(big, n, 1.0))
            target = np.where(big[:, :, None], target * rr[:, :, None], target)
        walk = self.walk
        up = walk + self._accel
        down = walk - self._accel
        v = np.where(
            walk < target, np.where(up > target, target, up), np.where(down < target, target, down)
        )
        frozen = self.frozen
        if frozen.any():
            v[frozen] = 0.0
        w = v[:, :, 2]
        set_w = (w != walk[:, :, 2]) | (w != 0.0)
        walk[:] = v
        vx, vy = v[:, :, 0], v[:, :, 1]
        c, s = cos(heading), sin(heading)
        return c * vx - s * vy, s * vx + c * vy, w.copy(), set_w

    def _write_rows(
        self,
        idx: np.ndarray,
        sel: Any,
        ticks: np.ndarray,
        t0: np.ndarray,
        st: np.ndarray,
        sa: np.ndarray,
        ka: np.ndarray,
    ) -> None:
        need = int(ticks[sel].max()) + 1
        cap = self._rows.shape[1]
        if need > cap:
            grown = np.zeros((self.n, max(need, 2 * cap), WIDTH))
            grown[:, :cap] = self._rows
            self._rows = grown
        row = self._row
        row[:, 0] = ticks
        row[:, 1] = t0
        row[:, 2:12] = st
        row[:, 12:17] = sa
        row[:, 17:22] = ka
        row[:, 22:32] = self.obs[0][:, :10]
        row[:, 32:42] = self.obs[1][:, :10]
        row[:, 42] = self.last_d_star
        self._rows[idx, ticks[idx]] = row[idx]

    def _judge(
        self, idx: np.ndarray, t: np.ndarray, bx: np.ndarray, by: np.ndarray, sp: np.ndarray
    ) -> list[BatchPlayed]:
        """``Referee.judge`` for every slot: the arrays find the slots with a decision,
        the slot's own referee gives it."""
        cfg = self.config
        contact = self.contact_t[idx]
        kicked = ~np.isnan(contact)
        aby = np.abs(by)
        decided = (bx > self._ref_line) & (aby < self._half_goal)
        decided |= (
            (aby > self._half_width)
            | (bx < self._back_x)
            | (bx > self._far)
            | ((bx > self._goal_x) & (aby >= self._half_goal))
        )
        since = t - contact
        decided |= kicked & (
            ((since > 0.1) & (sp < cfg.ball_rest_speed)) | (since > cfg.settle_limit_s)
        )
        decided |= ~kicked & ~self.kick_commanded[idx] & (t >= cfg.time_limit_s)
        ended: list[BatchPlayed] = []
        for i in np.flatnonzero(decided).tolist():
            slot = int(idx[i])
            s = self.slots[slot]
            assert s is not None
            tt = float(t[i])
            outcome = s.referee.judge(tt, float(bx[i]), float(by[i]), float(sp[i]))
            if outcome is None:  # pragma: no cover - the arrays and the referee disagree
                raise RuntimeError(f"slot {slot}: the batch's referee and the core's disagree")
            detail: dict[str, object] = {"outcome": outcome.value, "reason": s.referee.reason}
            s.events.append(Event(int(self.tick[slot]), tt, "outcome", detail))
            ended.append(self._finish(slot, s, tt))
        return ended

    def _finish(self, slot: int, s: _Slot, t: float) -> BatchPlayed:
        ticks = int(self.tick[slot])
        trace = _trace_of(self._rows[slot, :ticks], s) if self.keep_traces else None
        # PenaltyTrial.result: the last d*, else the last defined one of the trace's rows
        last = float(self.last_d_star[slot])
        if math.isnan(last):
            last = float(self._defined[slot])
        final = None if math.isnan(last) else last
        outcome = s.referee.outcome
        assert outcome is not None
        result = TrialResult(s.index, s.seed, outcome, t, s.referee.kick_command_t, final)
        s.ms = s.mk = s.mb = None  # views of memory that release_field lets go
        release_field(s.bodies)
        self.slots[slot] = None
        self.active[slot] = False
        return BatchPlayed(slot, result, trace)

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
        s.events.append(Event(tick, t, "kick", {"contact_t": s.kick_contact_t}))

    def _command_dive(self, slot: int, side: int, t: float, tick: int) -> None:
        s = self.slots[slot]
        assert s is not None
        s.dive_side = side
        self.dived[slot] = True
        s.dive_land_t = t + self.config.dive.fall_s
        self.frozen[slot, 1] = True
        self.timed[slot] = True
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


def _pose_of(h: object) -> tuple[float, float, float]:
    p = get_position(h)
    a = get_angle(h)
    return (p.x, p.y, a if -_PI < a <= _PI else wrap_angle(a))


def _d_star1(s: tuple[float, float, float], k: tuple[float, float, float], line_x: float) -> float:
    sx, sy, theta = s
    if math.cos(theta) <= _MIN_COS:
        return math.nan
    return math.hypot(k[0] - line_x, k[1] - (sy + math.tan(theta) * (line_x - sx)))


def _d_star(s: np.ndarray, k: np.ndarray, line_x: float) -> np.ndarray:
    """``metrics.d_star`` of each row, NaN where undefined."""
    theta = s[:, 2]
    d = hypot(k[:, 0] - line_x, k[:, 1] - (s[:, 1] + tan(theta) * (line_x - s[:, 0])))
    return np.where(cos(theta) <= _MIN_COS, np.nan, d)


_INT_COLUMNS = (15, 16, 20, 21)  # kick and dive of both actions


def _trace_of(rows: np.ndarray, s: _Slot) -> Trace:
    """The rows as ``Trace.flat`` holds them: ints where the core writes ints, None for
    an undefined d*."""
    n = rows.shape[0]
    flat: list[Any] = rows.ravel().tolist()
    flat[0::WIDTH] = range(n)
    for c in _INT_COLUMNS:
        flat[c::WIDTH] = rows[:, c].astype(np.int64).tolist()
    for i in np.flatnonzero(np.isnan(rows[:, 42])).tolist():
        flat[i * WIDTH + 42] = None
    return Trace(flat, s.events, s.annotations)


# --- playing sets in a batch ----------------------------------------------------------------


class BatchPlayer(Protocol):
    """An agent that plays many trials of one set at once (``agents.batched``).

    ``start_trial(slot, index)`` is called in the set's trial order; ``act(obs, slots)``
    gets the (m, 13) observations of the slots it plays this tick and answers (m, 5)
    actions; ``end_trial(slot, outcome)`` as each trial ends (in the order they end).
    """

    name: str

    def reset(self, geometry: FieldGeometry, role: Any, seed: int) -> None: ...
    def start_trial(self, slot: int, index: int) -> None: ...
    def act(self, obs: np.ndarray, slots: np.ndarray) -> np.ndarray: ...
    def end_trial(self, slot: int, outcome: Outcome) -> None: ...


def is_batched(player: object) -> bool:
    """Whether ``player`` plays many trials at once (it says so with ``batched = True``)."""
    return getattr(player, "batched", False) is True


@dataclass(slots=True)
class SetJob:
    """One set for ``play_sets``: two players (batched or scalar), trials, the set's seed.

    A set whose players are both batched plays up to the batch's size of its trials at
    once; with a scalar player, one trial at a time (its slot beside the others').
    """

    striker: Any
    keeper: Any
    trials: int
    seed: int
    played: list[PlayedTrial] | None = None  # PlayedTrial in trial order, once played
    _next: int = 0
    _running: dict[int, int] | None = None  # slot -> trial index

    @property
    def capacity(self) -> int:
        return 1 << 30 if is_batched(self.striker) and is_batched(self.keeper) else 1


def play_sets(
    jobs: Sequence[SetJob],
    slots: int = 64,
    config: TrialConfig | None = None,
    geometry: FieldGeometry = DEFAULT_GEOMETRY,
    keep_traces: bool = True,
    keep_annotations: bool = True,
) -> list[list[PlayedTrial]]:
    """Play every job's set in one batch of ``slots``; each set's ``PlayedTrial``s in
    trial order (the trace ``None`` with ``keep_traces=False``).

    Per set, as ``rollout.iter_set``: both players reset with the set's agent seeds,
    trial ``i`` has seed ``trial_seed(seed, i)``, ``start_trial`` in trial order (the
    striker first), ``end_trial`` as each trial ends. A scalar player acts on its
    ``Observation`` and its annotations go into the trace as ``play_tick`` records them
    (``keep_annotations``).
    """
    batch = TrialBatch(slots, config, geometry, keep_traces)
    owner: list[SetJob | None] = [None] * slots
    for job in jobs:
        if job.trials < 0:
            raise ValueError(f"a set has 0 or more trials, not {job.trials}")
        job.striker.reset(geometry, Role.STRIKER, agent_seed(job.seed, Role.STRIKER))
        job.keeper.reset(geometry, Role.KEEPER, agent_seed(job.seed, Role.KEEPER))
        job.played = [None] * job.trials  # type: ignore[list-item]
        job._next = 0
        job._running = {}
    sa = np.zeros((slots, ACTION_WIDTH))
    ka = np.zeros((slots, ACTION_WIDTH))

    def fill() -> None:
        free = batch.free_slots()
        for job in jobs:
            running = job._running
            assert running is not None
            while free and job._next < job.trials and len(running) < job.capacity:
                slot = free.pop(0)
                i = job._next
                job._next += 1
                batch.start(slot, trial_seed(job.seed, i), i)
                for p in (job.striker, job.keeper):
                    if is_batched(p):
                        p.start_trial(slot, i)
                    else:
                        p.start_trial(i)
                running[slot] = i
                owner[slot] = job

    def act(job: SetJob, slot_list: list[int], obs: tuple[np.ndarray, np.ndarray]) -> None:
        arr = np.array(slot_list)
        notes: list[Any] = []
        for side, (p, out) in enumerate(((job.striker, sa), (job.keeper, ka))):
            if is_batched(p):
                out[arr] = p.act(obs[side][arr], arr)
                continue
            for slot in slot_list:
                a = sanitize_action(p.act(batch.observation(slot, side)))
                out[slot] = (a[0], a[1], a[2], 1.0 if a[3] else 0.0, float(a[4]))
        if keep_annotations and job.capacity == 1:  # a scalar player's (batched ones have none)
            for slot in slot_list:
                for side, p in enumerate((job.striker, job.keeper)):
                    if is_batched(p):
                        continue
                    note = p.annotation()
                    if note is not None:
                        role = "striker" if side == 0 else "keeper"
                        tick = int(batch.tick[slot])
                        notes.append((slot, (tick, role, plain_annotation(note))))
            for slot, note in notes:
                batch.annotate(slot, [note])

    fill()
    while batch.active.any():
        obs = batch.observations()
        for job in jobs:
            assert job._running is not None
            if job._running:
                act(job, list(job._running), obs)
        for played in batch.step(sa, ka):
            job_ = owner[played.slot]
            assert job_ is not None and job_._running is not None and job_.played is not None
            i = job_._running.pop(played.slot)
            owner[played.slot] = None
            outcome = played.result.outcome
            for p in (job_.striker, job_.keeper):
                if is_batched(p):
                    p.end_trial(played.slot, outcome)
                else:
                    p.end_trial(outcome)
            job_.played[i] = PlayedTrial(played.result, played.trace)  # type: ignore[arg-type]
        fill()
    return [list(job.played or []) for job in jobs]
