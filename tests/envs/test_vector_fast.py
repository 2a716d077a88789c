"""FastStepAsyncVectorEnv: the step through shared memory steps as gymnasium's own vector envs."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv

import arena_env
from arena_env.fast_step import FastStepAsyncVectorEnv, WorkerDiedError

KEEPER: dict[str, Any] = {"opponent": "feint", "time_limit_s": 7.0}


class Traced(gym.Wrapper[Any, Any, Any, Any]):
    """An env whose trial's trace ``call("trace")`` reads (the trial itself does not pickle)."""

    def trace(self) -> tuple[list[Any], list[Any]]:
        trace = self.env.unwrapped.trial.trace  # type: ignore[attr-defined]
        return list(trace.flat), list(trace.events)


def keeper() -> gym.Env[Any, Any]:
    return Traced(gym.make(arena_env.KEEPER_ID, **KEEPER))


def assert_same(got: Any, want: Any, where: str = "", ordered: bool = True) -> None:
    """Equal values of equal types: arrays of the same dtype and shape, dicts of the same keys.

    ``ordered``: the dicts' keys in the same order too (gymnasium's sync vector env puts
    ``final_obs`` and ``final_info`` after the reset's keys, its async one before).
    """
    assert type(got) is type(want), (where, type(got), type(want))
    if isinstance(want, dict):
        if ordered:
            assert list(got) == list(want), (where, list(got), list(want))
        assert sorted(got) == sorted(want), (where, sorted(got), sorted(want))
        for k in want:
            assert_same(got[k], want[k], f"{where}.{k}", ordered)
    elif isinstance(want, np.ndarray):
        assert (got.dtype, got.shape) == (want.dtype, want.shape), (where, got, want)
        if want.dtype == object:
            for a, b in zip(got.tolist(), want.tolist(), strict=True):
                assert_same(a, b, where, ordered)
        else:
            assert np.array_equal(got, want, equal_nan=want.dtype.kind == "f"), (where, got, want)
    elif isinstance(want, tuple):
        assert len(got) == len(want), where
        for k, (a, b) in enumerate(zip(got, want, strict=True)):
            assert_same(a, b, f"{where}[{k}]", ordered)
    else:
        assert got == want or (got != got and want != want), (where, got, want)


def run_side_by_side(
    envs: list[gym.vector.VectorEnv[Any, Any, Any]], steps: int, seed: int = 3
) -> dict[str, int]:
    """Step ``envs`` with the same random actions, resets and calls; assert the same results.

    Keys in the same order as ``envs[0]``'s but for a ``SyncVectorEnv``'s. A reset of
    env 0 alone at step 100 puts the envs out of step, so one env's info has
    an ``outcome`` when the other's has not; a seeded reset of all at step 450; calls,
    get_attr and set_attr between steps; the trials' traces compared now and then.
    Returns what was seen (terminations, ...).
    """
    n = envs[0].num_envs
    seen = {"terminated": 0, "truncated": 0, "one_ended": 0, "final_info": 0, "nonzero_reward": 0}
    ordered = [not isinstance(e, SyncVectorEnv) for e in envs]

    def same(results: list[Any], where: str) -> None:
        for other, order in zip(results[1:], ordered[1:], strict=True):
            assert_same(other, results[0], where, order)

    same([e.reset(seed=seed) for e in envs], "reset")
    rng = np.random.default_rng(seed)
    disabled = envs[0].metadata["autoreset_mode"] == AutoresetMode.DISABLED
    for k in range(steps):
        actions = rng.uniform(-0.3, 0.3, (n, 4))
        results = [e.step(actions) for e in envs]
        same(results, f"step {k}")
        _, rewards, terminated, truncated, info = results[0]
        seen["terminated"] += int(terminated.sum())
        seen["truncated"] += int(truncated.sum())
        ended = terminated | truncated
        seen["one_ended"] += int(ended.any() and not ended.all())
        seen["final_info"] += int("final_info" in info)
        seen["nonzero_reward"] += int((rewards != 0).any())
        if k == 100 or (disabled and ended.any()):
            mask = (np.arange(n) == 0) if k == 100 else ended.copy()
            if disabled:
                mask |= ended
            same([e.reset(options={"reset_mask": mask}) for e in envs], f"reset at {k}")
        if k == 450:
            same([e.reset(seed=seed + 1) for e in envs], f"reset at {k}")
        if k % 97 == 5:
            got = [e.get_attr("opponent_name") for e in envs]
            assert got[0] == ("feint",) * n and all(g == got[0] for g in got)
            for e in envs:
                e.set_attr("label", [f"env {i} at {k}" for i in range(n)])
            assert all(e.get_attr("label") == envs[0].get_attr("label") for e in envs)
            frames = [e.call("render") for e in envs]
            assert all(f == frames[0] for f in frames)
        if k % 97 == 5 or k == steps - 1:  # the trials' traces, tick by tick
            traces = [e.call("trace") for e in envs]
            assert all(t == traces[0] for t in traces) and len(traces[0][0][0]) > 0
    return seen


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_fast_step_steps_as_gymnasium_in_every_autoreset_mode(mode: AutoresetMode) -> None:
    fast = FastStepAsyncVectorEnv([keeper] * 2, autoreset_mode=mode, copy=False)
    assert fast._fast
    envs = [
        fast,
        AsyncVectorEnv([keeper] * 2, autoreset_mode=mode),  # gymnasium's, its defaults
        SyncVectorEnv([keeper] * 2, autoreset_mode=mode),
    ]
    try:
        seen = run_side_by_side(envs, 800)
    finally:
        for e in envs:
            e.close()
    # the cases the comparison went through (one seed: the same every run)
    assert seen["terminated"] >= 2 and seen["nonzero_reward"] >= 2
    assert seen["one_ended"] >= 2  # one env's info had keys (an outcome) the other's had not
    assert (seen["final_info"] > 0) == (mode == AutoresetMode.SAME_STEP)


class OddInfo(gym.Wrapper[Any, Any, Any, Any]):
    """Infos the shared row cannot carry, in turn: nested, a numpy number, a key with ``_``,
    an int the row's int64 takes, a long string, a bool; and one new key for good."""

    def step(self, action: Any) -> Any:
        observation, reward, terminated, truncated, info = self.env.step(action)
        tick = info["tick"]
        info = dict(info)
        extra: list[dict[str, Any]] = [
            {},
            {"nested": {"a": tick, "b": [tick]}},
            {"f32": np.float32(tick / 3)},
            {"_private": tick},
            {"big": 2**62 + tick},
            {"note": "x" * 300},
            {"flag": tick % 2 == 0},
            {"flag": tick % 2 == 0, "count": tick * 7},
        ]
        info.update(extra[(tick // 5) % len(extra)])
        if tick > 60:
            info["later"] = float(tick)
        return observation, reward, terminated, truncated, info


def odd_keeper() -> gym.Env[Any, Any]:
    return OddInfo(keeper())


@pytest.mark.parametrize("options", [{}, {"max_concurrency": 1, "plain_actions": False}])
def test_infos_the_row_cannot_carry_come_through_the_slot_and_the_pipe(
    options: dict[str, Any],
) -> None:
    # info_bytes=200: a schema fits its slot, the 300-character note goes down the pipe
    fast = FastStepAsyncVectorEnv([odd_keeper] * 2, info_bytes=200, **options)
    sync = SyncVectorEnv([odd_keeper] * 2)
    try:
        run_side_by_side([fast, sync], 200)
    finally:
        fast.close()
        sync.close()


def test_an_action_space_not_of_floats_steps_down_the_pipes() -> None:
    fns: list[Callable[[], gym.Env[Any, Any]]] = [lambda: gym.make("CartPole-v1")] * 2
    fast, sync = FastStepAsyncVectorEnv(fns), SyncVectorEnv(fns)
    assert not fast._fast
    try:
        results = [e.reset(seed=1) for e in (fast, sync)]
        assert_same(results[0], results[1])
        for k in range(120):  # past the end of an episode: the autoreset
            actions = np.array([k % 2, (k // 3) % 2])
            assert_same(fast.step(actions), sync.step(actions), f"step {k}")
    finally:
        fast.close()
        sync.close()


class Boom(gym.Wrapper[Any, Any, Any, Any]):
    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        if out[4]["tick"] == 7 and self.get_wrapper_attr("label") == "boom":
            raise RuntimeError(f"boom at tick {out[4]['tick']}")
        return out


def boom_keeper() -> gym.Env[Any, Any]:
    return Boom(keeper())


@pytest.mark.filterwarnings("ignore::UserWarning")  # gymnasium logs the worker's traceback
@pytest.mark.parametrize("cls", [FastStepAsyncVectorEnv, AsyncVectorEnv])
def test_an_exception_in_a_workers_step_is_raised_here(cls: type[AsyncVectorEnv]) -> None:
    envs = cls([boom_keeper] * 2)
    try:
        envs.reset(seed=0)
        envs.set_attr("label", ["calm", "boom"])
        for _ in range(6):
            envs.step(np.zeros((2, 4)))
        with pytest.raises(RuntimeError, match="boom at tick 7"):
            envs.step(np.zeros((2, 4)))
    finally:
        envs.close()
    assert all(p.exitcode is not None for p in envs.processes)


def test_a_killed_worker_raises_and_close_returns() -> None:
    envs = arena_env.async_vector_env(arena_env.KEEPER_ID, 2, **KEEPER)
    envs.reset(seed=0)
    envs.step(np.zeros((2, 4)))  # both workers are in their step loops now
    victim = envs.processes[1]
    assert victim.pid is not None
    os.kill(victim.pid, signal.SIGKILL)
    victim.join()
    with pytest.raises(WorkerDiedError, match=r"worker 1 \(pid \d+, exit code -9\)"):
        envs.step(np.zeros((2, 4)))
    assert isinstance(WorkerDiedError("x"), EOFError)  # what gymnasium's pipe would raise
    with pytest.raises(WorkerDiedError, match="close this env"):
        envs.step(np.zeros((2, 4)))
    envs.close()
    assert all(p.exitcode is not None for p in envs.processes)


class Held(gym.Wrapper[Any, Any, Any, Any]):
    """Tick 5's step waits for ``RELEASE`` (the test holds it to time out a step)."""

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        if out[4]["tick"] == 5 and self.get_wrapper_attr("label") == "held":
            HOLDING.set()
            RELEASE.wait()
        return out


class Gate:
    """A flag in shared memory that a forked worker polls: unlike ``mp.Event`` (a
    Condition), it still works after a process waiting on it is killed (a killed waiter
    left the Condition's count behind, and the next ``set`` waited for it for ever)."""

    def __init__(self) -> None:
        self.flag = mp.get_context("fork").RawValue("b", 0)

    def clear(self) -> None:
        self.flag.value = 0

    def set(self) -> None:
        self.flag.value = 1

    def wait(self) -> None:
        while not self.flag.value:
            time.sleep(0.001)


RELEASE = Gate()
HOLDING = Gate()  # set by the held step once it waits for RELEASE


def held_keeper() -> gym.Env[Any, Any]:
    return Held(keeper())


def test_close_returns_when_a_worker_dies_in_a_pending_step() -> None:
    RELEASE.clear()
    HOLDING.clear()
    envs = FastStepAsyncVectorEnv([held_keeper] * 2, context="fork")
    try:
        envs.reset(seed=0)
        envs.set_attr("label", ["calm", "held"])
        for _ in range(4):
            envs.step(np.zeros((2, 4)))
        envs.step_async(np.zeros((2, 4)))  # worker 1 holds its step (tick 5)
        HOLDING.wait()  # killed while it waits, not before
        victim = envs.processes[1]
        assert victim.pid is not None
        os.kill(victim.pid, signal.SIGKILL)
        victim.join()
        with pytest.warns(UserWarning, match="pending call to `step`"):
            envs.close()  # finds the worker dead instead of waiting for its step
        assert all(p.exitcode is not None for p in envs.processes)
    finally:
        RELEASE.set()
        envs.close(terminate=True)


@pytest.mark.parametrize("then", ["step", "get_attr", "close"])
def test_a_step_that_times_out_raises_and_the_next_command_waits_for_it(then: str) -> None:
    RELEASE.clear()
    fast = FastStepAsyncVectorEnv([held_keeper] * 2, context="fork")
    sync = SyncVectorEnv([keeper] * 2)
    try:
        assert_same(fast.reset(seed=2), sync.reset(seed=2))
        fast.set_attr("label", ["held", "calm"])
        actions = np.full((2, 4), 0.2)
        for _ in range(4):
            assert_same(fast.step(actions), sync.step(actions))
        fast.step_async(actions)
        with pytest.raises(mp.TimeoutError, match=r"timed out after 0\.2 second"):
            fast.step_wait(timeout=0.2)
        sync.step(actions)  # the late step happens all the same
        RELEASE.set()
        if then == "close":
            fast.close()
            assert all(p.exitcode == 0 for p in fast.processes)
            return
        if then == "get_attr":
            assert fast.get_attr("label") == ("held", "calm")
        for _ in range(3):
            assert_same(fast.step(actions), sync.step(actions))
        fast.step_async(actions)
        got = fast.step_wait(timeout=30.0)  # in time: no error
        assert_same(got, sync.step(actions))
    finally:
        RELEASE.set()
        fast.close()
        sync.close()


def test_close_with_terminate_and_a_step_pending() -> None:
    envs = arena_env.async_vector_env(arena_env.KEEPER_ID, 2, **KEEPER)
    envs.reset(seed=0)
    envs.step(np.zeros((2, 4)))
    envs.step_async(np.zeros((2, 4)))
    with pytest.warns(UserWarning, match="pending call to `step`"):  # as gymnasium's warns
        envs.close(terminate=True)
    assert all(p.exitcode is not None for p in envs.processes)
    again = arena_env.async_vector_env(arena_env.KEEPER_ID, 2, **KEEPER)
    again.reset(seed=0)
    again.step_async(np.zeros((2, 4)))
    with pytest.warns(UserWarning, match="pending call to `step`"):
        again.close()  # waits for the step, then closes the workers
    assert all(p.exitcode == 0 for p in again.processes)


def test_bad_actions_and_arguments_are_refused() -> None:
    envs = arena_env.async_vector_env(arena_env.KEEPER_ID, 2, **KEEPER)
    try:
        envs.reset(seed=0)
        with pytest.raises(ValueError, match=r"actions of shape \(4,\); this env takes \(2, 4\)"):
            envs.step(np.zeros(4))
        envs.step(np.zeros((2, 4)))  # nothing was sent: the env steps on
    finally:
        envs.close()
    with pytest.raises(ValueError, match="shared_memory=True"):
        FastStepAsyncVectorEnv([keeper], shared_memory=False)
    with pytest.raises(ValueError, match="its own worker"):
        FastStepAsyncVectorEnv([keeper], worker=lambda *a: None)


def test_async_vector_env_gives_it() -> None:
    # gym.make_vec(id, n) is the native BatchVectorEnv now (tests/envs/test_batch_vector.py)
    envs = arena_env.async_vector_env(arena_env.KEEPER_ID, 2, opponent="feint")
    try:
        assert isinstance(envs, FastStepAsyncVectorEnv)
        envs.reset(seed=0)
        envs.step(np.zeros((2, 4)))
    finally:
        envs.close()
    plain = gym.make_vec(arena_env.KEEPER_ID, num_envs=2, vectorization_mode="async")
    assert type(plain) is AsyncVectorEnv  # gymnasium's own, when asked for by name
    plain.close()


@pytest.mark.parametrize("context", ["spawn", "forkserver"])
def test_other_start_methods(context: str) -> None:
    # the shared memory, the semaphores and the lock reach a worker pickled, not forked
    fast = arena_env.async_vector_env(arena_env.KEEPER_ID, 2, context=context, **KEEPER)
    sync = SyncVectorEnv([keeper] * 2)
    try:
        assert_same(fast.reset(seed=4), sync.reset(seed=4))
        for k in range(40):
            actions = np.full((2, 4), 0.01 * k)
            assert_same(fast.step(actions), sync.step(actions), f"step {k}", ordered=True)
        assert fast.get_attr("opponent_name") == ("feint", "feint")
    finally:
        fast.close()
        sync.close()
