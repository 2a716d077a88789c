"""``async_vector_env``: an ``AsyncVectorEnv`` of the arena's envs set up for this kind of step.

A control tick of the penalty trial costs about 40 us of CPU; a round trip through
an ``AsyncVectorEnv`` worker's pipe costs more than that (measured in
docs/envs.md, "Vector environments"). So what decides the speed-up of more workers
is the work around the pipes, and this sets up what is ours to set:

- each worker process is pinned to its own core (``os.sched_setaffinity``, round
  robin over the cores this process may use), so the scheduler does not stack two
  workers woken by the same process on one core while the other idles;
- ``copy=False``: the batch of observations is the shared-memory array itself, not
  a deep copy a step (read it before the next ``step``, or copy it yourself);
- observations come back through shared memory (gymnasium's default).

``pin_workers=False`` and ``copy=True`` give gymnasium's own behaviour back.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym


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


def async_vector_env(
    env_id: str,
    num_envs: int,
    *,
    pin_workers: bool = True,
    copy: bool = False,
    context: str | None = None,
    **kwargs: Any,
) -> gym.vector.AsyncVectorEnv:
    """``num_envs`` copies of ``gym.make(env_id, **kwargs)``, one per worker process.

    ``pin_workers``: worker i runs on core i modulo the cores available (Linux; a
    no-op where ``os.sched_setaffinity`` is missing). ``copy``, ``context``: as
    ``gymnasium.vector.AsyncVectorEnv``'s.
    """
    if num_envs < 1:
        raise ValueError(f"num_envs must be at least 1, not {num_envs}")
    cpus: list[int | None] = [None]
    if pin_workers and hasattr(os, "sched_setaffinity"):
        cpus = list(sorted(os.sched_getaffinity(0)))
    fns = [_pinned(env_id, cpus[i % len(cpus)], kwargs) for i in range(num_envs)]
    return gym.vector.AsyncVectorEnv(fns, copy=copy, context=context)
