"""The worker process of ``FastStepAsyncVectorEnv``: gymnasium's pipe protocol, and a step loop.

The pipe commands are those of gymnasium 1.4's ``AsyncVectorEnv`` (``reset``,
``reset-noop``, ``step``, ``close``, ``_call``, ``_setattr``, ``_check_spaces``),
with the same answers; ``_step_loop`` adds the loop of ``FastStepAsyncVectorEnv``:
wait on "go", step with the action in shared memory, answer in shared memory, post
"done" (the last worker of a step to end posts the main process's one semaphore),
until the main process sets the worker's command to ``LEAVE``. The
worker's autoreset state lives across both, so a ``get_attr`` between two steps
changes nothing.

Shared memory, one byte array for all the workers (``Layout``): the rewards, the
actions, then per env its status, its info's length, its command, its two flags,
and a slot for its pickled info.
"""

from __future__ import annotations

import pickle
import sys
import traceback
from collections.abc import Callable
from functools import partial
from multiprocessing.connection import Connection
from multiprocessing.queues import Queue
from multiprocessing.synchronize import Semaphore
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium.spaces import Box
from gymnasium.spaces.utils import is_space_dtype_shape_equiv
from gymnasium.vector.utils import write_to_shared_memory
from gymnasium.vector.vector_env import AutoresetMode

from arena_env.info_table import INFO_VALUES, RowWriter, dump_schema

ACTION_FLOATS = 64  # an env's slot for its action, in float64s
# a step's status: its info in its row of numbers (and its schema in its slot, when that
# changed), pickled in its slot, down the pipe; or its step raised
PENDING, ROW, ROW_SCHEMA, PICKLED, ON_PIPE, ERROR = 0, 1, 2, 3, 4, 5
STEP, LEAVE = 0, 1  # a worker's command when "go" wakes it


def _aligned(n: int) -> int:
    return (n + 7) // 8 * 8


class Views(NamedTuple):
    rewards: np.ndarray  # float64 (n,)
    values: np.ndarray  # float64 (n, INFO_VALUES): each env's info as a row (info_table)
    actions: np.ndarray  # float64 (n, ACTION_FLOATS)
    status: np.ndarray  # int32 (n,)
    info_length: np.ndarray  # int32 (n,)
    command: np.ndarray  # int32 (n,)
    remaining: np.ndarray  # int32 (1,): the workers of this step that have not ended it
    terminated: np.ndarray  # bool (n,)
    truncated: np.ndarray  # bool (n,)
    info: np.ndarray  # uint8 (n, info_bytes)

    @property
    def values_int(self) -> np.ndarray:
        """``values`` read as int64 (the info's ints and bools)."""
        return self.values.view(np.int64)


class Layout(NamedTuple):
    num_envs: int
    info_bytes: int

    def _parts(self) -> list[tuple[str, Any, tuple[int, ...]]]:
        n = self.num_envs
        return [
            ("rewards", np.float64, (n,)),
            ("values", np.float64, (n, INFO_VALUES)),
            ("actions", np.float64, (n, ACTION_FLOATS)),
            ("status", np.int32, (n,)),
            ("info_length", np.int32, (n,)),
            ("command", np.int32, (n,)),
            ("remaining", np.int32, (1,)),
            ("terminated", np.bool_, (n,)),
            ("truncated", np.bool_, (n,)),
            ("info", np.uint8, (n, self.info_bytes)),
        ]

    @property
    def size(self) -> int:
        return sum(
            _aligned(int(np.prod(shape)) * np.dtype(t).itemsize) for _, t, shape in self._parts()
        )

    def views(self, memory: Any) -> Views:
        """Numpy views of each part of ``memory`` (a ``RawArray`` of ``size`` bytes)."""
        buf = np.frombuffer(memory, dtype=np.uint8)
        parts, at = [], 0
        for _, t, shape in self._parts():
            nbytes = int(np.prod(shape)) * np.dtype(t).itemsize
            parts.append(buf[at : at + nbytes].view(t).reshape(shape))
            at += _aligned(nbytes)
        return Views(*parts)


class Shared(NamedTuple):
    """What the main process and the workers share.

    The memory, a "go" semaphore a worker, and one "done" semaphore that the last
    worker to end a step posts (``remaining``, under ``lock``): the main process then
    sleeps and wakes once a step, however many workers there are.
    """

    layout: Layout
    memory: Any  # multiprocessing RawArray of layout.size bytes
    go: list[Semaphore]
    done: Semaphore
    lock: Any  # multiprocessing Lock

    def end_step(self, views: Views) -> None:
        """A worker's step is over (its answer written): post "done" if it was the last."""
        with self.lock:
            left = int(views.remaining[0]) - 1
            views.remaining[0] = left
        if left == 0:
            self.done.release()


Step = tuple[Any, Any, Any, Any, dict[str, Any]]


class _Stepper:
    """An env's step and reset with gymnasium's autoreset for ``mode``."""

    def __init__(self, env: gym.Env[Any, Any], mode: AutoresetMode) -> None:
        self.env, self.mode = env, mode
        self.autoreset = False  # NEXT_STEP: the last step ended the episode

    def reset(self, kwargs: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        observation, info = self.env.reset(**kwargs)
        self.autoreset = False
        return observation, info

    def step(self, action: Any) -> Step:
        env, mode = self.env, self.mode
        if mode == AutoresetMode.NEXT_STEP:
            if self.autoreset:
                observation, info = env.reset()
                self.autoreset = False
                return observation, 0, False, False, info
            observation, reward, terminated, truncated, info = env.step(action)
            self.autoreset = bool(terminated or truncated)
            return observation, reward, terminated, truncated, info
        if mode == AutoresetMode.SAME_STEP:
            observation, reward, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                final_observation, final_info = observation, info
                observation, reset_info = env.reset()
                info = {"final_info": final_info, "final_obs": final_observation, **reset_info}
            return observation, reward, terminated, truncated, info
        if mode == AutoresetMode.DISABLED:
            return env.step(action)
        raise ValueError(f"Unexpected autoreset_mode: {mode}")


def _observation_writer(
    space: gym.Space[Any], index: int, shared_memory: Any
) -> Callable[[Any], None]:
    """Writes env ``index``'s observation where ``AsyncVectorEnv.observations`` reads it."""
    if isinstance(space, Box) and hasattr(shared_memory, "get_obj"):
        size = int(np.prod(space.shape))
        whole = np.frombuffer(shared_memory.get_obj(), dtype=space.dtype)
        mine, dtype = whole[index * size : (index + 1) * size], space.dtype

        def write(observation: Any) -> None:
            mine[:] = np.asarray(observation, dtype=dtype).reshape(-1)

        return write
    return lambda observation: write_to_shared_memory(space, index, observation, shared_memory)


class _Worker:
    def __init__(
        self,
        shared: Shared,
        plain_actions: bool,
        index: int,
        env: gym.Env[Any, Any],
        pipe: Connection,
        shared_memory: Any,
        autoreset_mode: AutoresetMode,
        semaphore: Semaphore | None,
    ) -> None:
        self.index, self.env, self.pipe, self.semaphore = index, env, pipe, semaphore
        self.shared, self.plain_actions = shared, plain_actions
        self.views = shared.layout.views(shared.memory)
        self.stepper = _Stepper(env, autoreset_mode)
        self.write_observation = _observation_writer(env.observation_space, index, shared_memory)
        self.in_loop = False

    def _limited(self, fn: Callable[[], Any]) -> Any:
        """``fn()`` holding a permit of ``max_concurrency``'s semaphore, if there is one."""
        if self.semaphore is None:
            return fn()
        with self.semaphore:
            return fn()

    def command(self, command: str, data: Any) -> bool:
        """Answer one pipe command; False after ``close``."""
        env, pipe = self.env, self.pipe
        if command == "reset":
            observation, info = self._limited(lambda: self.stepper.reset(data))
            self.write_observation(observation)
            pipe.send(((None, info), True))
        elif command == "reset-noop":
            pipe.send(((None, {}), True))
        elif command == "step":
            observation, *rest = self._limited(lambda: self.stepper.step(data))
            self.write_observation(observation)
            pipe.send(((None, *rest), True))
        elif command == "_step_loop":
            self.in_loop = True
            self.step_loop()
            self.in_loop = False
        elif command == "close":
            pipe.send((None, True))
            return False
        elif command == "_call":
            name, args, kwargs = data
            if name in ("reset", "step", "close", "_setattr", "_check_spaces"):
                raise ValueError(
                    f"Trying to call function `{name}` with `call`, use `{name}` directly instead."
                )
            attr = env.get_wrapper_attr(name)
            pipe.send((attr(*args, **kwargs) if callable(attr) else attr, True))
        elif command == "_setattr":
            env.set_wrapper_attr(*data)
            pipe.send((None, True))
        elif command == "_check_spaces":
            mode, observation_space, action_space = data
            same = (
                observation_space == env.observation_space
                if mode == "same"
                else is_space_dtype_shape_equiv(observation_space, env.observation_space)
            )
            pipe.send(((same, action_space == env.action_space), True))
        else:
            raise RuntimeError(f"Received unknown command `{command}`.")
        return True

    def step_loop(self) -> None:
        """Step at each "go" until the command is ``LEAVE``."""
        i, views, stepper, write = self.index, self.views, self.stepper, self.write_observation
        go, end_step = self.shared.go[i], partial(self.shared.end_step, views)
        shape = self.env.action_space.shape or ()
        row = views.actions[i, : int(np.prod(shape))]
        plain = self.plain_actions and len(shape) == 1
        slot, cap = memoryview(views.info[i]), self.shared.layout.info_bytes
        rewards, terminated, truncated = views.rewards, views.terminated, views.truncated
        status, info_length, command = views.status, views.info_length, views.command
        row_writer = RowWriter(views.values[i], views.values_int[i])
        while True:
            go.acquire()
            if command[i] == LEAVE:
                command[i] = STEP
                return
            action = tuple(row.tolist()) if plain else row.reshape(shape).copy()
            if self.semaphore is None:
                observation, reward, term, trunc, info = stepper.step(action)
            else:
                observation, reward, term, trunc, info = self._limited(
                    partial(stepper.step, action)
                )
            write(observation)
            rewards[i], terminated[i], truncated[i] = reward, term, trunc
            if not row_writer.write(info):
                blob, answer = pickle.dumps(info, protocol=pickle.HIGHEST_PROTOCOL), PICKLED
            elif row_writer.new_schema is None:
                status[i] = ROW
                end_step()
                continue
            else:
                blob, answer = dump_schema(row_writer.new_schema), ROW_SCHEMA
            if len(blob) <= cap:
                slot[: len(blob)] = blob
                info_length[i], status[i] = len(blob), answer
                end_step()
            else:  # after "done": a big info may not fit the pipe's buffer before it is read
                row_writer.forget()  # the main process did not get the schema
                status[i] = ON_PIPE
                end_step()
                self.pipe.send(info)


def worker(
    shared: Shared,
    plain_actions: bool,
    index: int,
    env_fn: Callable[[], gym.Env[Any, Any]],
    pipe: Connection,
    parent_pipe: Connection,
    shared_memory: Any,
    error_queue: Queue[Any],
    autoreset_mode: AutoresetMode,
    semaphore: Semaphore | None,
) -> None:
    """A worker process: gymnasium's ``worker=`` signature after the two bound arguments."""
    env = env_fn()
    parent_pipe.close()
    me = _Worker(shared, plain_actions, index, env, pipe, shared_memory, autoreset_mode, semaphore)
    try:
        while me.command(*pipe.recv()):
            pass
    except (KeyboardInterrupt, Exception):
        error_type, error, _ = sys.exc_info()
        error_queue.put((index, error_type, error, traceback.format_exc()))
        if me.in_loop:  # the main process waits on "done", not on the pipe
            me.views.status[index] = ERROR
            shared.end_step(me.views)
        else:
            pipe.send((None, False))
    finally:
        env.close()
