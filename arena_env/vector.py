"""``async_vector_env``: an ``AsyncVectorEnv`` of the arena's envs set up for this kind of step.

A control tick of the penalty trial costs about 40 us of CPU; a round trip through
an ``AsyncVectorEnv`` worker's pipe costs more than that (measured in
docs/envs.md, "Vector environments"). So what decides the speed-up of more workers
is the work around the pipes, and this sets up what is ours to set:

- the step goes through shared memory and semaphores, not the pipes
  (``arena_env.fast_step.FastStepAsyncVectorEnv``; everything else keeps
  gymnasium's pipe protocol);
- with ``pin_workers=True``, each worker process is pinned to its own core
  (``os.sched_setaffinity``, round robin over the cores this process may use), so the
  scheduler does not stack two workers woken by the same process on one core while the
  other idles; off by default, since on a machine busy with other work a pinned worker
  waits for its one core (issue 24: 0.96x for two workers against one, pinned, 1.48x
  unpinned, on a busy 2-core machine);
- each env gets its action as four Python floats, not a numpy row;
- ``copy=False``: the batch of observations is the shared-memory array itself, not
  a deep copy a step (read it before the next ``step``, or copy it yourself);
- observations come back through shared memory (gymnasium's default).

``fast_step=False`` gives gymnasium's pipes back (with ``PlainActionsAsyncVectorEnv``
for the plain actions); ``fast_step=False, plain_actions=False, copy=True`` gives
gymnasium's own behaviour.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from arena_env.fast_step import FastStepAsyncVectorEnv


def _pinned(
    env_id: str, cpu: int | None, kwargs: dict[str, Any]
) -> Callable[[], gym.Env[Any, Any]]:
    parent = os.getpid()

    def make() -> gym.Env[Any, Any]:
        # AsyncVectorEnv also calls the first of these in this process, to read the
        # spaces: only a worker pins itself (pinning this process would put it on
        # worker 0's core)
        if cpu is not None and os.getpid() != parent:
            os.sched_setaffinity(0, {cpu})
        return gym.make(env_id, **kwargs)

    return make


class PlainActionsAsyncVectorEnv(gym.vector.AsyncVectorEnv):
    """An ``AsyncVectorEnv`` that sends each worker its action as a tuple of Python floats.

    Gymnasium pickles each env's action row, a numpy array, into the worker's pipe:
    14-28 us to pickle and 4-11 to unpickle here, against 3-6 and under 2 for four
    floats (docs/envs.md, "Vector environments"). The
    arena's envs take any four numbers (``agents.policy.action_from_vector``), and
    float64 to a Python float is exact, so a trace is the same either way.
    """

    def step_async(self, actions: Any) -> None:
        rows = np.asarray(actions, dtype=np.float64).tolist()
        super().step_async([tuple(r) for r in rows])


def async_vector_env(
    env_id: str,
    num_envs: int,
    *,
    fast_step: bool = True,
    pin_workers: bool = False,
    plain_actions: bool = True,
    copy: bool = False,
    context: str | None = None,
    autoreset_mode: str | gym.vector.AutoresetMode = gym.vector.AutoresetMode.NEXT_STEP,
    **kwargs: Any,
) -> gym.vector.AsyncVectorEnv:
    """``num_envs`` copies of ``gym.make(env_id, **kwargs)``, one per worker process.

    ``fast_step``: a ``FastStepAsyncVectorEnv`` (the step through shared memory
    and semaphores), else gymnasium's pipes. ``pin_workers``: worker i runs on core
    i modulo the cores available (Linux; a no-op where ``os.sched_setaffinity`` is
    missing). ``plain_actions``: each env gets its action as a tuple of Python
    floats (without ``fast_step``: a ``PlainActionsAsyncVectorEnv``, else gymnasium's
    own class). ``copy``, ``context``, ``autoreset_mode``: as
    ``gymnasium.vector.AsyncVectorEnv``'s.
    """
    if num_envs < 1:
        raise ValueError(f"num_envs must be at least 1, not {num_envs}")
    cpus: list[int | None] = [None]
    if pin_workers and hasattr(os, "sched_setaffinity"):
        cpus = list(sorted(os.sched_getaffinity(0)))
    fns = [_pinned(env_id, cpus[i % len(cpus)], kwargs) for i in range(num_envs)]
    common: dict[str, Any] = {"copy": copy, "context": context, "autoreset_mode": autoreset_mode}
    if fast_step:
        return FastStepAsyncVectorEnv(fns, plain_actions=plain_actions, **common)
    cls = PlainActionsAsyncVectorEnv if plain_actions else gym.vector.AsyncVectorEnv
    return cls(fns, **common)


def striker_vector_env(num_envs: int = 1, **kwargs: Any) -> gym.vector.AsyncVectorEnv:
    """``gym.make_vec("ShapingArena/Striker-v0", n)``'s vector env: ``async_vector_env``'s."""
    return async_vector_env("ShapingArena/Striker-v0", num_envs, **kwargs)


def keeper_vector_env(num_envs: int = 1, **kwargs: Any) -> gym.vector.AsyncVectorEnv:
    """``gym.make_vec("ShapingArena/Keeper-v0", n)``'s vector env: ``async_vector_env``'s."""
    return async_vector_env("ShapingArena/Keeper-v0", num_envs, **kwargs)
