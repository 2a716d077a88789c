"""Policies in seats: any callable ``observation vector -> action vector`` as an ``Agent``.

A trained policy sees exactly what the environments of ``arena_env`` give it:
``observation_vector(obs)``, 13 float64 numbers (below), and answers 4 numbers
``[dx, dy, dtheta, command]``, decoded by ``action_from_vector``. So a policy
trained in ``ShapingArena/Keeper-v0`` plays unchanged in ``arena play``, in a
tournament and as a network client (``arena agent``).

Spec rule (``is_policy_spec``): the agent registry's names (``bis``, ``human-model:7``)
never hold a dot or a slash, so a spec whose part before the last colon does is
a Python callable: ``package.module:function`` (imported as uvicorn imports
``module:app``: the current directory first on ``sys.path``) or
``path/to/file.py:function``. A top-level module, ``mypol:act``, reads like an
agent and its variant, so ``agents.registry.make_agent`` tries it as a policy only
when no agent of the registry has the name before the colon (``is_module_spec``).
The callable is the policy; it is called with the observation vector and keeps
whatever state it needs. Only the command line loads policies: a server never
imports code because a request named it (``make_agent(..., policies=False)``).

Decision rate: ``SPEC@K`` (``mypol:act@5``) calls the policy at ticks 0, K, 2K, ...
of each trial and holds its action for the K ticks between, as an env with
``ticks_per_step=K`` holds a learner's action: a policy trained at K ticks a step
plays in a seat as it was trained (the kick, an edge of the command, is pressed
once either way). Without ``@K`` it is called every control tick. The count is of
``act`` calls since ``start_trial``: a tick each in-process and in lockstep matches.

Observation vector (field frame, metres, seconds, radians; the robot's own
``Observation`` with its sensing noise and delay):
  0-2   own x, y, theta          3-5   opponent x, y, theta (as exchanged)
  6-7   ball x, y                8-9   ball vx, vy
  10    kicked (0 or 1)          11    opponent dived (0 or 1)   12   t (s)
Action vector: dx, dy, dtheta in [-1, 1] (fractions of the maximum speeds,
forward, left, counter-clockwise); ``command``: for the striker, kick while it
is > 0.5 (the kick starts on the press, as a button's edge); for the keeper,
dive to its left (+y of its own frame) at > 0.5, to its right at < -0.5.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import Agent
from arena_core.types import Action, Observation, Role

OBS_SIZE = 13
ACT_SIZE = 4
COMMAND_THRESHOLD = 0.5
MAX_EVERY = 1000  # as an env's ticks_per_step
_MODULE_SPEC = re.compile(r"[A-Za-z_][A-Za-z0-9_]*:[A-Za-z_][A-Za-z0-9_.]*(@[^@]*)?")
OBS_FIELDS = (
    *("own_x", "own_y", "own_theta", "opp_x", "opp_y", "opp_theta"),
    *("ball_x", "ball_y", "ball_vx", "ball_vy", "kicked", "opponent_dived", "t"),
)
# Bounds of the observation Box: far outside anything a trial reaches (the field
# with its surround is 10.4 m x 7.4 m, the kick 1.6 m/s); values are clipped to them.
POSITION_BOUND = 20.0
VELOCITY_BOUND = 10.0
TIME_BOUND = 3600.0
OBS_LOW = np.array(
    [-POSITION_BOUND, -POSITION_BOUND, -math.pi] * 2
    + [-POSITION_BOUND] * 2
    + [-VELOCITY_BOUND] * 2
    + [0.0, 0.0, 0.0]
)
OBS_HIGH = np.array(
    [POSITION_BOUND, POSITION_BOUND, math.pi] * 2
    + [POSITION_BOUND] * 2
    + [VELOCITY_BOUND] * 2
    + [1.0, 1.0, TIME_BOUND]
)

Policy = Callable[[np.ndarray], Any]


def observation_vector(obs: Observation) -> np.ndarray:
    """``obs`` as the 13 float64 numbers above, clipped to the observation Box."""
    own, opp, ball, vel = obs.own, obs.opponent, obs.ball, obs.ball_velocity
    v = np.array(
        (*own, *opp, *ball, *vel, 1.0 if obs.kicked else 0.0, 1.0 if obs.opponent_dived else 0.0,
         obs.t),
        dtype=np.float64,
    )  # fmt: skip
    p, q = POSITION_BOUND, VELOCITY_BOUND
    # Headings are wrapped into (-pi, pi] by the sensing already; the rest is checked in
    # Python, which costs less than clipping the array on every tick.
    if (
        -p <= own[0] <= p
        and -p <= own[1] <= p
        and -p <= opp[0] <= p
        and -p <= opp[1] <= p
        and -p <= ball[0] <= p
        and -p <= ball[1] <= p
        and -q <= vel[0] <= q
        and -q <= vel[1] <= q
        and obs.t <= TIME_BOUND
    ):
        return v
    return np.clip(v, OBS_LOW, OBS_HIGH, out=v)


def action_from_vector(a: Any, role: Role) -> Action:
    """Four numbers as the role's ``Action``; ValueError if there are not four."""
    if type(a) is not np.ndarray or a.shape != (ACT_SIZE,):
        a = np.asarray(a, dtype=np.float64).reshape(-1)
        if a.shape != (ACT_SIZE,):
            raise ValueError(f"a policy's action has {ACT_SIZE} numbers, got {a.size}")
    dx, dy, dtheta, command = a.tolist()
    if role is Role.STRIKER:
        return Action(dx, dy, dtheta, command > COMMAND_THRESHOLD, 0)
    dive = 1 if command > COMMAND_THRESHOLD else -1 if command < -COMMAND_THRESHOLD else 0
    return Action(dx, dy, dtheta, False, dive)


def action_vector(a: Action, role: Role) -> np.ndarray:
    """The inverse of ``action_from_vector``: an ``Action`` as the env's four numbers."""
    command = (1.0 if a.kick else 0.0) if role is Role.STRIKER else float(a.dive)
    return np.array((a.dx, a.dy, a.dtheta, command), dtype=np.float64)


class PolicyAgent(Agent):
    """An ``Agent`` that plays ``policy(observation_vector(obs))`` at each tick."""

    def __init__(self, name: str, policy: Policy) -> None:
        super().__init__()
        self.name = name
        self.policy = policy

    def act(self, obs: Observation) -> Action:
        return action_from_vector(self.policy(observation_vector(obs)), self.role)


class HeldPolicyAgent(PolicyAgent):
    """A ``PolicyAgent`` that decides every ``every`` ticks and holds its action between.

    A class of its own: the batched forms (``agents/batched.py``) take the exact
    ``PolicyAgent`` only, so a held policy plays one trial at a time inside a batch.
    """

    def __init__(self, name: str, policy: Policy, every: int) -> None:
        super().__init__(name, policy)
        self.every = every
        self._calls = 0
        self._held: Action | None = None

    def start_trial(self, index: int) -> None:
        self._calls = 0
        self._held = None

    def act(self, obs: Observation) -> Action:
        if self._held is None or self._calls % self.every == 0:
            self._held = action_from_vector(self.policy(observation_vector(obs)), self.role)
        self._calls += 1
        return self._held


def split_rate(spec: str) -> tuple[str, int]:
    """``SPEC@K`` as (SPEC, K); (spec, 1) without ``@``. ValueError for a bad K."""
    base, at, every = spec.rpartition("@")
    if not at:
        return spec, 1
    if not every.isdigit() or not 1 <= int(every) <= MAX_EVERY:
        raise ValueError(
            f"{spec!r}: the decision rate @K is a whole number of ticks in 1..{MAX_EVERY}"
        )
    return base, int(every)


def is_policy_spec(spec: str) -> bool:
    """Whether ``spec`` names a Python callable by a dotted module or a file path
    (rather than an agent of the registry); ``@K`` aside."""
    target, sep, attr = spec.rpartition(":")
    return bool(sep and attr and ("." in target or "/" in target or os.sep in target))


def is_module_spec(spec: str) -> bool:
    """Whether ``spec`` could be ``module:function`` of a top-level module (``mypol:act``)."""
    return _MODULE_SPEC.fullmatch(spec) is not None


def load_callable(spec: str) -> Any:
    """The object named by ``module:attr`` or ``file.py:attr``; ValueError if missing.

    ``spec`` without ``@K``. A top-level module is imported too (``mypol:act``).
    """
    if not (is_policy_spec(spec) or is_module_spec(spec)):
        raise ValueError(f"not a policy spec (module:function or file.py:function): {spec!r}")
    target, _, attr = spec.rpartition(":")
    if target.endswith(".py") or "/" in target or os.sep in target:
        module = _import_file(Path(target))
    else:
        cwd = os.getcwd()
        if cwd not in sys.path:
            sys.path.insert(0, cwd)
        try:
            module = importlib.import_module(target)
        except ModuleNotFoundError as e:
            raise ValueError(f"policy {spec!r}: no module {e.name!r}") from None
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"policy {spec!r}: {target} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"policy {spec!r} is not callable")
    return obj


def _import_file(path: Path) -> Any:
    if not path.is_file():
        raise ValueError(f"policy file not found: {path}")
    name = "arena_policy_" + "_".join(path.resolve().with_suffix("").parts[-3:]).replace("-", "_")
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ValueError(f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # before exec: the tournament's worker processes pickle by name
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def policy_agent(spec: str) -> PolicyAgent:
    """The ``PolicyAgent`` of ``spec`` (``SPEC@K``: a ``HeldPolicyAgent``); ValueError
    with a one-line reason."""
    base, every = split_rate(spec)
    policy = load_callable(base)
    return PolicyAgent(spec, policy) if every == 1 else HeldPolicyAgent(spec, policy, every)
