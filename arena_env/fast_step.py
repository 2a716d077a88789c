"""``FastStepAsyncVectorEnv``: an ``AsyncVectorEnv`` whose ``step`` skips the pipes.

Gymnasium's ``AsyncVectorEnv`` sends every step's action down a
``multiprocessing`` pipe and reads the answer back from it. On this machine one
such round trip costs 50-55 us of wall time and about 30 us of the main process's
CPU a worker, against a control tick of the trial of about 40 us: the pipes, not
the trial, decided how much a second worker gave (docs/envs.md, "Vector
environments"). A round trip through two POSIX semaphores costs 13-18 us and
8-10 us of the main process's CPU.

So here, once the first ``step`` comes, each worker leaves the pipe loop for a step
loop (``arena_env.step_worker``): it waits on its own "go" semaphore, reads its
action from shared memory, steps (autoreset as gymnasium's ``NEXT_STEP``,
``SAME_STEP`` or ``DISABLED``), writes the observation into gymnasium's shared
observation memory, the reward and the flags into shared arrays, the info as a row
of numbers (``arena_env.info_table``; pickled into a slot, or down the pipe, when
it is not plain numbers), and the last worker to end the step posts the one "done"
semaphore of the main process. Every other command (reset, call, get_attr,
set_attr, render, close) first sends the workers back to the pipe loop and then
goes through gymnasium's own protocol.

What stays as in gymnasium: the same observations, rewards, flags and infos (the
same keys, masks and dtypes as ``VectorEnv._add_info`` gives; the key order of
gymnasium's ``AsyncVectorEnv``); ``step_wait(timeout)`` raises
``multiprocessing.TimeoutError``; an exception in a worker's step is raised here
(``error_queue``). What is added: a worker that dies during a step raises
``WorkerDiedError`` within ``LIVENESS_S`` instead of hanging (the env is then only
good for ``close``); after a timed-out step, the next command first waits for that
late step to end, so its answers never pass for the next step's.

The fast step needs ``shared_memory=True`` and a ``Box`` action space of floats of
at most ``ACTION_FLOATS`` numbers; the env then gets its action as float64 (as a
tuple of Python floats with ``plain_actions``, which the arena's envs take
exactly). With another action space the step goes down the pipes.
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import time
from collections.abc import Callable, Sequence
from copy import deepcopy
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import logger
from gymnasium.error import AlreadyPendingCallError, NoAsyncCallError
from gymnasium.spaces import Box
from gymnasium.vector.async_vector_env import AsyncState

from arena_env.info_table import Plan, Plans
from arena_env.step_worker import (
    ACTION_FLOATS,
    ERROR,
    LEAVE,
    ON_PIPE,
    PENDING,
    PICKLED,
    ROW,
    ROW_SCHEMA,
    Layout,
    Shared,
    worker,
)

LIVENESS_S = 0.1  # a wait on a worker checks every this often that the worker is alive

__all__ = ["ACTION_FLOATS", "LIVENESS_S", "FastStepAsyncVectorEnv", "WorkerDiedError"]


class WorkerDiedError(EOFError):
    """A worker process ended during a step (an ``EOFError``, as gymnasium's pipe gives)."""


class FastStepAsyncVectorEnv(gym.vector.AsyncVectorEnv):
    """``gymnasium.vector.AsyncVectorEnv`` with the step through shared memory and semaphores.

    Takes ``AsyncVectorEnv``'s arguments except ``worker`` (its own, in
    ``arena_env.step_worker``), and ``shared_memory`` must stay ``True``.
    ``plain_actions``: each env gets its action as a tuple of Python floats, not a
    float64 numpy row. ``info_bytes``: each env's slot for its pickled info.
    """

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gym.Env[Any, Any]]],
        *,
        plain_actions: bool = True,
        info_bytes: int = 4096,
        **kwargs: Any,
    ) -> None:
        if kwargs.get("worker") is not None:
            raise ValueError("FastStepAsyncVectorEnv runs its own worker; do not pass worker=")
        if not kwargs.get("shared_memory", True):
            raise ValueError("FastStepAsyncVectorEnv needs shared_memory=True")
        ctx = mp.get_context(kwargs.get("context"))
        layout = Layout(len(env_fns), info_bytes)
        self._shared = Shared(
            layout,
            ctx.RawArray("B", layout.size),
            [ctx.Semaphore(0) for _ in env_fns],
            ctx.Semaphore(0),
            ctx.Lock(),
        )
        self._looping = False  # the workers are in their step loops
        self._late: list[int] | None = None  # the workers of a timed-out step, until it ends
        self._broken = False  # a worker ended during a step
        self._views = layout.views(self._shared.memory)
        self._plan_cache = Plans()
        self._plans: list[Plan | None] = [None] * len(env_fns)  # each worker's info schema
        self._common_plan: Plan | None = None  # the plan of every worker, if they share one
        self._all_rows = [ROW] * len(env_fns)
        super().__init__(env_fns, worker=partial(worker, self._shared, plain_actions), **kwargs)
        space = self.single_action_space
        self._fast = (
            isinstance(space, Box)
            and np.issubdtype(space.dtype, np.floating)
            and space.shape is not None
            and int(np.prod(space.shape)) <= ACTION_FLOATS
        )
        if self._fast:
            size = int(np.prod(space.shape or ()))
            self._actions = self._views.actions[:, :size]
            self._action_shape = (self.num_envs, *(space.shape or ()))
        self._info_memory = [row.data for row in self._views.info]

    # the step

    def step_async(self, actions: Any) -> None:
        if not self._fast:
            super().step_async(actions)
            return
        self._assert_is_running()
        if self._state != AsyncState.DEFAULT:
            raise AlreadyPendingCallError(
                f"Calling `step_async` while waiting for a pending call to "
                f"`{self._state.value}` to complete.",
                str(self._state.value),
            )
        if self._broken:
            raise WorkerDiedError("a worker ended during an earlier step: close this env")
        batch = np.asarray(actions, dtype=np.float64)
        if batch.shape != self._action_shape:
            raise ValueError(f"actions of shape {batch.shape}; this env takes {self._action_shape}")
        self._finish_late_steps()
        if not self._looping:
            for pipe in self.parent_pipes:
                pipe.send(("_step_loop", None))
            self._looping = True
        views = self._views
        self._actions[:] = batch.reshape(self.num_envs, -1)
        views.status[:] = PENDING
        views.remaining[0] = self.num_envs
        for go in self._shared.go:
            go.release()
        self._state = AsyncState.WAITING_STEP

    def step_wait(self, timeout: float | None = None) -> Any:
        if not self._fast:
            return super().step_wait(timeout)
        self._assert_is_running()
        if self._state != AsyncState.WAITING_STEP:
            raise NoAsyncCallError(
                "Calling `step_wait` without any prior call to `step_async`.",
                AsyncState.WAITING_STEP.value,
            )
        deadline = None if timeout is None else time.perf_counter() + timeout
        ended = self._wait_done(deadline)
        self._state = AsyncState.DEFAULT
        views = self._views
        statuses = views.status.tolist()
        if not ended:
            pending = [i for i, s in enumerate(statuses) if s == PENDING]
            dead = [i for i in pending if not self.processes[i].is_alive()]
            self._late = pending  # their answers come later: "done" is posted then
            self._drop_answers([i for i, s in enumerate(statuses) if s != PENDING])
            if dead:
                self._raise_died(dead)
            raise mp.TimeoutError(
                f"The call to `step_wait` has timed out after {timeout} second(s)."
            )
        common = self._common_plan
        if statuses != self._all_rows:  # a new schema, or an info not in its row
            for i, status in enumerate(statuses):
                if status == ROW_SCHEMA:
                    self._read_schema(i)
            common = self._common_plan
            if not all(s in (ROW, ROW_SCHEMA) for s in statuses):
                common = None
        if common is not None:
            infos = common.merge(views.values, views.values_int)
        else:
            successes, infos = [], {}
            for i, status in enumerate(statuses):
                successes.append(status != ERROR)
                if status != ERROR:
                    infos = self._add_info(infos, self._info_of(i, status), i)
            self._raise_if_errors(successes)
        return (
            deepcopy(self.observations) if self.copy else self.observations,
            views.rewards.copy(),
            views.terminated.copy(),
            views.truncated.copy(),
            infos,
        )

    def _read_schema(self, i: int) -> None:
        """Take the schema worker ``i`` left in its slot as its rows' from now on."""
        plans = self._plans
        plans[i] = self._plan_cache.get(self._info_memory[i][: int(self._views.info_length[i])])
        first = plans[0]
        same = first is not None and first.columnar and all(p is first for p in plans)
        self._common_plan = first if same else None

    def _info_of(self, i: int, status: int) -> dict[str, Any]:
        """Env ``i``'s info, from wherever its worker left it."""
        if status in (ROW, ROW_SCHEMA):
            plan = self._plans[i]
            assert plan is not None
            return plan.schema.decode(self._views.values[i], self._views.values_int[i])
        if status == PICKLED:
            info: dict[str, Any] = pickle.loads(
                self._info_memory[i][: int(self._views.info_length[i])]
            )
            return info
        if status == ON_PIPE:
            pipe = self.parent_pipes[i]
            assert pipe is not None
            info = pipe.recv()
            return info
        raise RuntimeError(f"worker {i} answered with status {status}")

    def _drop_answers(self, answered: list[int]) -> None:
        """Read what a step left that the next one needs (a schema, the pipe), not its results.

        Raises the error of a step that raised.
        """
        successes = [True] * self.num_envs
        for i in answered:
            status = int(self._views.status[i])
            successes[i] = status != ERROR
            if status == ROW_SCHEMA:
                self._read_schema(i)
            elif status == ON_PIPE:
                self._info_of(i, status)
        self._raise_if_errors(successes)

    # waiting on the workers

    def _wait_done(self, deadline: float | None) -> bool:
        """Take "done" (every worker has ended the step); False at the deadline, or once a
        worker that had not ended it has exited."""
        done, processes, status = self._shared.done, self.processes, self._views.status
        while True:
            left = LIVENESS_S
            if deadline is not None:
                left = max(0.0, min(left, deadline - time.perf_counter()))
            if done.acquire(True, left):
                return True
            if any(s == PENDING and not processes[i].is_alive() for i, s in enumerate(status)):
                return bool(done.acquire(False))  # the last may have posted just before
            if deadline is not None and time.perf_counter() >= deadline:
                return False

    def _raise_died(self, dead: list[int]) -> None:
        self._broken = True  # "remaining" will not reach 0 again: no more steps
        codes = []
        for i in dead:
            pipe = self.parent_pipes[i]
            if pipe is not None:
                pipe.close()
                self.parent_pipes[i] = None  # type: ignore[call-overload]
            process = self.processes[i]
            codes.append(f"{i} (pid {process.pid}, exit code {process.exitcode})")
        raise WorkerDiedError(f"worker {', '.join(codes)} ended during a step")

    def _finish_late_steps(self) -> None:
        """Wait for a step that timed out, so that its answers do not pass for the next one's."""
        late = self._late
        if late is None or self._broken:
            return
        if not self._wait_done(None):
            self._raise_died([i for i in late if not self.processes[i].is_alive()])
        self._late = None
        self._drop_answers(late)

    def _leave_loop(self) -> None:
        """Send the workers back to the pipe loop, for a command of gymnasium's protocol."""
        if not self._looping or self._state != AsyncState.DEFAULT:
            return
        self._finish_late_steps()
        for i, pipe in enumerate(self.parent_pipes):
            if pipe is not None:
                self._views.command[i] = LEAVE
                self._shared.go[i].release()
        self._looping = False

    # gymnasium's pipe commands, after leaving the step loops

    def reset_async(
        self,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> None:
        self._leave_loop()
        super().reset_async(seed=seed, options=options)

    def call_async(self, name: str, /, *args: object, **kwargs: object) -> None:
        self._leave_loop()
        super().call_async(name, *args, **kwargs)

    def set_attr(self, name: str, values: list[Any] | tuple[Any] | object) -> None:
        self._leave_loop()
        super().set_attr(name, values)

    def close_extras(self, timeout: float | None = None, terminate: bool = False) -> None:
        if self._looping and not terminate:
            try:
                if self._state == AsyncState.WAITING_STEP:
                    logger.warn("Calling `close` while waiting for a pending call to `step`.")
                    self.step_wait(timeout)
                if timeout is not None and self._late is not None:
                    terminate = True  # a late step may never end: do not wait for it
                else:
                    self._leave_loop()
            except (mp.TimeoutError, WorkerDiedError):
                terminate = True  # gymnasium's close terminates after a timeout too
        for i, process in enumerate(self.processes):
            pipe = self.parent_pipes[i]
            if pipe is not None and not process.is_alive():
                pipe.close()  # a worker that ended cannot answer "close"
                self.parent_pipes[i] = None  # type: ignore[call-overload]
        super().close_extras(timeout=timeout, terminate=terminate)
