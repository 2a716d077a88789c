"""Batched forms of the cheap agents: one object plays many trials of a set at once.

``batched(agent)`` gives the batched form of a built agent, or None when it has
none; ``arena_core.batch.play_sets`` then plays that agent's set one trial at a
time beside the others. A batched agent acts on the (m, 13) observation vectors of
the slots it plays (``agents.policy``'s layout) and answers (m, 5) actions
``[dx, dy, dtheta, kick, dive]``; each does, row for row, the same floating-point
operations as its scalar agent, so a set's traces are the scalar set's
(tests/core/test_batch_agents.py):

- ``hag`` (``HeuristicGoalkeeper``) and ``feint``, ``corner`` (the baseline
  strikers): their per-trial draws (corner side, feint hold) are made in
  ``start_trial``, which the batch calls in the set's trial order, as the scalar
  set does; their ``act`` draws nothing.
- a policy whose callable says ``batched = True`` takes the (m, 13) array (clipped
  to the observation Box, as ``observation_vector`` does) and answers (m, 4)
  ``[dx, dy, dtheta, command]``, decoded as ``action_from_vector`` decodes a row.
- ``random`` and the human-model strikers draw from the set's generator at every
  tick, so a trial's draws depend on every earlier trial's length: they have no
  batched form (a set of theirs plays one trial at a time in the batch, still
  exact), nor have the learning or stateful agents (BIS, strategic, the keeper
  variants).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agents.base import Agent
from agents.goalkeeper_heuristic import GAIN, MIN_BALL_SPEED, HeuristicGoalkeeper
from agents.policy import (
    ACT_SIZE,
    COMMAND_THRESHOLD,
    OBS_HIGH,
    OBS_LOW,
    PolicyAgent,
)
from agents.striker_skills import POS_GAIN, STAND_OFF, TURN_GAIN
from agents.strikers_baseline import CornerStriker, FeintStriker, corner_target
from arena_core.batch import atan2, clip1, cos, hypot, sin, tan, wrap
from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.types import Outcome, Role


class BatchedAgent:
    """The batched player protocol of ``arena_core.batch`` with per-slot arrays."""

    batched = True
    name = "agent"
    roles: tuple[Role, ...] = (Role.STRIKER, Role.KEEPER)

    def __init__(self, slots: int = 1024) -> None:
        self.geometry: FieldGeometry = DEFAULT_GEOMETRY
        self.role = self.roles[0]
        self.rng = np.random.default_rng(0)
        self._size = slots

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        if role not in self.roles:
            raise ValueError(f"agent {self.name!r} cannot play {role.value}")
        self.geometry = geometry
        self.role = role
        self.rng = np.random.default_rng(seed)

    def _grow(self, slot: int, *arrays: str) -> None:
        """Make the per-slot arrays ``arrays`` long enough for ``slot``."""
        if slot < self._size:
            return
        size = max(slot + 1, 2 * self._size)
        for name in arrays:
            old = getattr(self, name)
            new = np.zeros(size, dtype=old.dtype)
            new[: old.size] = old
            setattr(self, name, new)
        self._size = size

    def start_trial(self, slot: int, index: int) -> None:
        """Called in the set's trial order, before the trial's first ``act``."""

    def act(self, obs: np.ndarray, slots: np.ndarray) -> np.ndarray:
        return np.zeros((obs.shape[0], 5))

    def end_trial(self, slot: int, outcome: Outcome) -> None:
        """Called as each trial ends (the order they end in)."""


def _actions(dx: np.ndarray, dy: np.ndarray, dth: np.ndarray) -> np.ndarray:
    out = np.zeros((dx.shape[0], 5))
    out[:, 0] = dx
    out[:, 1] = dy
    out[:, 2] = dth
    return out


class BatchedHAG(BatchedAgent):
    """``HeuristicGoalkeeper`` for many trials."""

    name = "hag"
    roles = (Role.KEEPER,)

    def act(self, obs: np.ndarray, slots: np.ndarray) -> np.ndarray:
        g = self.geometry
        line_x = g.keeper_line_x
        lim = g.box_half_width - g.robot_radius
        ox, oy, oth = obs[:, 0], obs[:, 1], obs[:, 2]
        theta = obs[:, 5]
        bx, by = obs[:, 6], obs[:, 7]
        y = np.where(cos(theta) <= 1e-3, by, by + tan(theta) * (line_x - bx))
        target = np.maximum(np.minimum(y, lim), -lim)  # HAG's clamp: y is never NaN here
        ey = target - oy
        ex = line_x - ox
        c, s = cos(oth), sin(oth)
        out = np.zeros((obs.shape[0], 5))
        gains = out[:, :3]
        gains[:, 0] = GAIN * (c * ex + s * ey)
        gains[:, 1] = GAIN * (-s * ex + c * ey)
        gains[:, 2] = 2.0 * wrap(math.pi - oth)
        out[:, :3] = clip1(gains)
        kicked = obs[:, 10] != 0.0
        if kicked.any():
            dive = self._dive(obs, kicked, c)
            diving = dive != 0
            out[diving] = 0.0
            out[diving, 4] = dive[diving]
        return out

    def _dive(self, obs: np.ndarray, kicked: np.ndarray, cos_own: np.ndarray) -> np.ndarray:
        g = self.geometry
        vx, vy = obs[:, 8], obs[:, 9]
        fast = kicked & (vx >= MIN_BALL_SPEED)
        safe_vx = np.where(fast, vx, 1.0)
        cross_y = obs[:, 7] + vy / safe_vx * (obs[:, 0] - obs[:, 6])
        off = cross_y - obs[:, 1]
        aoff = np.abs(off)
        reach = g.robot_radius + g.dive_reach + 0.1
        go = fast & ~((aoff < g.robot_radius * 0.5) | (aoff > reach))
        side_field = np.where(off > 0, 1.0, -1.0)
        side = np.where(side_field * cos_own > 0, 1, -1)
        return np.where(go, side, 0)


class _LineUp:
    """``striker_skills.approach``: ready to kick, and the walk of ``_line_up``."""

    @staticmethod
    def approach(
        obs: np.ndarray, aim: np.ndarray, g: FieldGeometry
    ) -> tuple[np.ndarray, np.ndarray]:
        m = obs.shape[0]
        ox, oy, oth = obs[:, 0], obs[:, 1], obs[:, 2]
        ballx, bally = obs[:, 6], obs[:, 7]
        d = g.robot_radius + g.ball_radius + STAND_OFF
        ex = ballx - d * cos(aim) - ox  # the kick spot's offset from the robot
        ey = bally - d * sin(aim) - oy
        bx, by = ballx - ox, bally - oy
        dists = hypot(np.concatenate((ex, bx)), np.concatenate((ey, by)))
        turn = wrap(aim - oth)
        ready = (dists[:m] < 0.03) & (np.abs(turn) < 0.06)
        dist_ball = dists[m:]
        near = dist_ball < g.robot_radius + g.ball_radius + 0.03
        if near.any():
            behind = cos(atan2(by, bx) - aim) > 0.9
            push = near & ~behind
            r = np.maximum(dist_ball, 1e-6)
            ex = np.where(push, ex - 0.5 * bx / r, ex)
            ey = np.where(push, ey - 0.5 * by / r, ey)
        c, s = cos(oth), sin(oth)
        walk = np.zeros((m, 5))
        gains = walk[:, :3]
        gains[:, 0] = POS_GAIN * (c * ex + s * ey)
        gains[:, 1] = POS_GAIN * (-s * ex + c * ey)
        gains[:, 2] = TURN_GAIN * turn
        walk[:, :3] = clip1(gains)  # times the skill's speed, 1.0: the same numbers
        return ready, walk


_KICK = np.array([0.0, 0.0, 0.0, 1.0, 0.0])


class BatchedCorner(BatchedAgent):
    """``CornerStriker`` for many trials."""

    name = "corner"
    roles = (Role.STRIKER,)

    def __init__(self, slots: int = 1024) -> None:
        super().__init__(slots)
        self.tx = np.zeros(slots)
        self.ty = np.zeros(slots)

    def start_trial(self, slot: int, index: int) -> None:
        self._grow(slot, "tx", "ty")
        side = 1 if self.rng.random() < 0.5 else -1
        g = self.geometry
        self.tx[slot], self.ty[slot] = corner_target(g.goal_line_x, g.half_goal, side)

    def act(self, obs: np.ndarray, slots: np.ndarray) -> np.ndarray:
        aim = atan2(self.ty[slots] - obs[:, 7], self.tx[slots] - obs[:, 6])
        ready, walk = _LineUp.approach(obs, aim, self.geometry)
        walk[ready] = _KICK
        return walk


class BatchedFeint(BatchedAgent):
    """``FeintStriker`` for many trials."""

    name = "feint"
    roles = (Role.STRIKER,)
    max_wait_s = FeintStriker.max_wait_s

    def __init__(self, slots: int = 1024) -> None:
        super().__init__(slots)
        self.side = np.zeros(slots)
        self.switched = np.zeros(slots, dtype=bool)
        self.lined_up_t = np.zeros(slots)
        self.has_lined_up = np.zeros(slots, dtype=bool)
        self.wait_s = np.zeros(slots)

    def start_trial(self, slot: int, index: int) -> None:
        self._grow(slot, "side", "switched", "lined_up_t", "has_lined_up", "wait_s")
        self.side[slot] = 1 if self.rng.random() < 0.5 else -1
        self.switched[slot] = False
        self.has_lined_up[slot] = False
        self.lined_up_t[slot] = 0.0
        self.wait_s[slot] = float(self.rng.uniform(0.0, self.max_wait_s))

    def act(self, obs: np.ndarray, slots: np.ndarray) -> np.ndarray:
        g = self.geometry
        side = self.side[slots]
        switched = self.switched[slots]
        # the corner aimed at: the first until the switch, then the other
        now_side = np.where(switched, -side, side)
        tx, ty = corner_target(g.goal_line_x, g.half_goal, 1)
        ty_side = now_side * ty  # corner_target: side * (half_goal - inset), the same product
        aim = atan2(ty_side - obs[:, 7], tx - obs[:, 6])
        ready, walk = _LineUp.approach(obs, aim, g)
        t = obs[:, 12]
        first = ~switched
        lined = self.has_lined_up[slots]
        newly = first & ready & ~lined
        lined_t = np.where(newly, t, self.lined_up_t[slots])
        lined = lined | newly
        switch = first & lined & (t - lined_t >= self.wait_s[slots])
        self.lined_up_t[slots] = lined_t
        self.has_lined_up[slots] = lined
        self.switched[slots] = switched | switch
        walk[switched & ready] = _KICK
        return walk


class BatchedPolicy(BatchedAgent):
    """A policy callable that takes (m, 13) observations and answers (m, 4) actions."""

    def __init__(self, name: str, policy: Any) -> None:
        super().__init__()
        self.name = name
        self.policy = policy

    def act(self, obs: np.ndarray, slots: np.ndarray) -> np.ndarray:
        a = np.asarray(self.policy(np.clip(obs, OBS_LOW, OBS_HIGH)), dtype=np.float64)
        if a.shape != (obs.shape[0], ACT_SIZE):
            raise ValueError(
                f"a batched policy answers ({obs.shape[0]}, {ACT_SIZE}) actions, not {a.shape}"
            )
        out = _actions(a[:, 0], a[:, 1], a[:, 2])
        command = a[:, 3]
        if self.role is Role.STRIKER:
            out[:, 3] = command > COMMAND_THRESHOLD
        else:
            out[:, 4] = np.where(
                command > COMMAND_THRESHOLD, 1.0, np.where(command < -COMMAND_THRESHOLD, -1.0, 0.0)
            )
        return out


class PerSet:
    """One set's view of a batched agent that many sets share (``play_sets`` asks the
    shared agent to act once a tick for all their slots, ``BatchPlayer``).

    A batched agent draws only in ``start_trial`` (its per-trial draws), so a set's own
    generator, seeded by the set's ``reset`` and put in the shared agent before each of
    the set's ``start_trial`` calls, gives the set's draws in the set's trial order: the
    scalar set's.
    """

    batched = True

    def __init__(self, shared: BatchedAgent) -> None:
        self.shared = shared
        self.name = shared.name
        self.rng = np.random.default_rng(0)

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        self.shared.reset(geometry, role, seed)
        self.rng = np.random.default_rng(seed)

    def start_trial(self, slot: int, index: int) -> None:
        self.shared.rng = self.rng
        self.shared.start_trial(slot, index)

    def act(self, obs: np.ndarray, slots: np.ndarray) -> np.ndarray:
        return self.shared.act(obs, slots)

    def end_trial(self, slot: int, outcome: Outcome) -> None:
        self.shared.end_trial(slot, outcome)


def batched(agent: Agent) -> BatchedAgent | None:
    """The batched form of ``agent`` (reset by the batch like any player), or None.

    Only the exact classes: a subclass (the keeper variants are HAG's) acts otherwise.
    """
    kind = type(agent)
    if kind is HeuristicGoalkeeper:
        return BatchedHAG()
    if kind is FeintStriker:
        return BatchedFeint()
    if kind is CornerStriker:
        return BatchedCorner()
    if kind is PolicyAgent and getattr(agent, "policy", None) is not None:
        policy = agent.policy  # type: ignore[attr-defined]
        if getattr(policy, "batched", False) is True:
            return BatchedPolicy(agent.name, policy)
    return None


__all__ = [
    "BatchedAgent",
    "BatchedCorner",
    "BatchedFeint",
    "BatchedHAG",
    "BatchedPolicy",
    "PerSet",
    "batched",
]
