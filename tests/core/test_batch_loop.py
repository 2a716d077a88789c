"""The batch's loop over the spaces: numba's compiled loop against the Python loop and
the scalar core (arena_core.batch.batch_loop, batch_jit)."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from agents.batched import batched
from agents.registry import make_agent
from arena_core.batch import SetJob, TrialBatch, batch_loop, play_sets
from arena_core.rollout import PlayedTrial, iter_set
from arena_core.types import Outcome, Role, TrialConfig

HAVE_NUMBA = True
try:
    import numba  # noqa: F401
except ImportError:  # pragma: no cover - the base install
    HAVE_NUMBA = False

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed")


def _canonical(p: PlayedTrial) -> str:
    assert p.trace is not None
    return json.dumps([p.trace.to_json(), p.result.to_json()])


def _feint_hag(trials: int, seed: int, slots: int) -> list[PlayedTrial]:
    s, k = batched(make_agent("feint", Role.STRIKER)), batched(make_agent("hag", Role.KEEPER))
    assert s is not None and k is not None
    return play_sets([SetJob(s, k, trials, seed)], slots)[0]


@needs_numba
def test_the_compiled_loop_is_taken_and_plays_as_the_python_loop(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """With numba installed and ARENA_BATCH_LOOP unset, a batch runs the compiled loop
    (one call a batch tick); its traces equal the Python loop's and the scalar set's."""
    monkeypatch.delenv(batch_loop.ENV, raising=False)
    assert TrialBatch(2).compiled
    before = batch_loop.loop_kind()["calls"]
    assert isinstance(before, int)
    fast = _feint_hag(16, 11, 8)
    calls = batch_loop.loop_kind()["calls"]
    assert isinstance(calls, int)
    longest = max(p.trace.ticks for p in fast if p.trace is not None)
    assert calls - before >= longest  # at least one call a batch tick, every tick
    monkeypatch.setenv(batch_loop.ENV, "python")
    assert not TrialBatch(2).compiled
    slow = _feint_hag(16, 11, 8)
    assert batch_loop.loop_kind()["calls"] == calls  # the Python loop made no call
    assert [_canonical(p) for p in fast] == [_canonical(p) for p in slow]
    ref = list(iter_set(make_agent("feint", Role.STRIKER), make_agent("hag", Role.KEEPER), 16, 11))
    assert [_canonical(p) for p in ref] == [_canonical(p) for p in fast]
    assert len({p.result.outcome for p in fast}) > 1


@needs_numba
def test_both_loops_keep_the_same_state_every_tick(monkeypatch: pytest.MonkeyPatch) -> None:
    """Two batches, one per loop, given the same random actions (kicks, dives, walks past
    the limits, timeouts), trials restarted as they end: the same state bit for bit after
    every tick, and the same traces."""
    config = TrialConfig(time_limit_s=4.0)
    monkeypatch.delenv(batch_loop.ENV, raising=False)
    fast = TrialBatch(6, config)
    monkeypatch.setenv(batch_loop.ENV, "python")
    slow = TrialBatch(6, config)
    assert fast.compiled and not slow.compiled
    rng = np.random.default_rng(7)
    started = 0
    ended: list[tuple[str, str]] = []
    outcomes = set()
    for _ in range(900):
        for slot in fast.free_slots():
            assert not slow.active[slot]
            fast.start(slot, 500 + started, started)
            slow.start(slot, 500 + started, started)
            started += 1
        fast.observations()
        slow.observations()
        a = rng.uniform(-1.3, 1.3, (2, 6, 5))
        a[0, :3, 0] = rng.uniform(0.2, 1.2, 3)  # in slots 0-2 the striker walks to the ball
        a[0, :3, 1:3] *= 0.2
        a[0, :, 3] = rng.random(6) < 0.1
        a[1, :, 4] = np.where(rng.random(6) < 0.02, rng.choice([-1.0, 1.0], 6), 0.0)
        a[1, :, 3] = 0.0
        a[0, :, 4] = 0.0
        got = fast.step(a[0], a[1])
        want = slow.step(a[0].copy(), a[1].copy())
        assert fast.state.tobytes() == slow.state.tobytes()
        assert fast.obs[0].tobytes() == slow.obs[0].tobytes()
        assert [p.slot for p in got] == [p.slot for p in want]
        for p, q in zip(got, want, strict=True):
            assert p.trace is not None and q.trace is not None
            ended.append((json.dumps(p.trace.to_json()), json.dumps(q.trace.to_json())))
            assert p.result == q.result
            outcomes.add(p.result.outcome)
    assert len(ended) > 6
    assert all(x == y for x, y in ended)
    assert Outcome.TIMEOUT in outcomes and len(outcomes) > 1
    events = [e for x, _ in ended for e in json.loads(x)["events"]]
    assert {"kick", "ball_struck", "dive"} <= {e["kind"] for e in events}


def test_the_python_loop_plays_the_scalar_set(monkeypatch: pytest.MonkeyPatch) -> None:
    """ARENA_BATCH_LOOP=python (the fallback of the base install): the scalar set's traces."""
    monkeypatch.setenv(batch_loop.ENV, "python")
    assert not TrialBatch(1).compiled
    ref = list(iter_set(make_agent("feint", Role.STRIKER), make_agent("hag", Role.KEEPER), 8, 4))
    got = _feint_hag(8, 4, 4)
    assert [_canonical(p) for p in ref] == [_canonical(p) for p in got]


@needs_numba
def test_the_compiled_hypot_and_wrap_are_pythons() -> None:
    """hypot2 is CPython's math.hypot and wrap_angle geometry's, bit for bit, on 200 000
    pairs of ball velocities and of any exponent, zeros, subnormals, infinities, NaN."""
    from arena_core.batch import batch_jit
    from arena_core.geometry import wrap_angle

    rng = np.random.default_rng(2024)
    k = 50_000
    x = np.concatenate(
        (
            rng.uniform(-12.0, 12.0, k),
            rng.uniform(-1.0, 1.0, k) * 10.0 ** rng.uniform(-320.0, 308.0, k),
            rng.uniform(-1e-3, 1e-3, k),
            rng.uniform(-12.0, 12.0, k),
            [0.0, -0.0, 5e-324, math.inf, -math.inf, math.nan, math.nan, 3.0, 1e308],
        )
    )
    y = np.concatenate(
        (
            rng.uniform(-12.0, 12.0, k),
            rng.uniform(-1.0, 1.0, k) * 10.0 ** rng.uniform(-320.0, 308.0, k),
            rng.uniform(-12.0, 12.0, k),
            x[3 * k : 4 * k] * (1.0 + rng.uniform(-1e-9, 1e-9, k)),
            [0.0, 0.0, 5e-324, math.nan, 1.0, 2.0, math.inf, 4.0, 1e308],
        )
    )
    got = np.empty_like(x)
    batch_jit.hypot_many(x, y, got)
    want = [math.hypot(a, b) for a, b in zip(x.tolist(), y.tolist(), strict=True)]
    assert [repr(v) for v in got.tolist()] == [repr(v) for v in want]
    assert batch_jit.hypot2(3.0, -4.0) == 5.0  # by hand
    a = np.concatenate((rng.uniform(-40.0, 40.0, k), [math.pi, -math.pi, 3.0 * math.pi, -7.0]))
    wrapped = np.empty_like(a)
    batch_jit.wrap_many(a, wrapped)
    want = [v if -math.pi < v <= math.pi else wrap_angle(v) for v in a.tolist()]
    assert wrapped.tolist() == want
    assert wrapped[-4] == math.pi and wrapped[-3] == math.pi  # (-pi, pi]: -pi is pi
    assert abs(wrapped[-1] - (2.0 * math.pi - 7.0)) < 1e-12  # by hand


def test_the_loop_is_chosen_by_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(batch_loop.ENV, "fast")
    with pytest.raises(ValueError, match="ARENA_BATCH_LOOP is one of auto, python, numba"):
        TrialBatch(1)
    monkeypatch.setenv(batch_loop.ENV, "python")
    assert batch_loop.prepare_loop() == "python"
    monkeypatch.setenv(batch_loop.ENV, " Numba ")
    assert batch_loop.wanted() == "numba"


def test_without_numba_the_python_loop_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """As in an install without numba: auto falls back to Python, numba says why not."""
    import arena_core.batch

    monkeypatch.setitem(sys.modules, "arena_core.batch.batch_jit", None)  # import fails
    monkeypatch.delattr(arena_core.batch, "batch_jit", raising=False)
    monkeypatch.setattr(batch_loop._Built, "tried", False)
    monkeypatch.setattr(batch_loop._Built, "kernel", None)
    monkeypatch.setattr(batch_loop._Built, "why_not", "")
    monkeypatch.delenv(batch_loop.ENV, raising=False)
    assert not TrialBatch(1).compiled
    assert "numba is not installed" in str(batch_loop.loop_kind()["why_not"])
    monkeypatch.setenv(batch_loop.ENV, "numba")
    with pytest.raises(RuntimeError, match="ARENA_BATCH_LOOP=numba, but there is no compiled"):
        TrialBatch(1)


def test_without_the_body_layout_the_loop_is_pythons(monkeypatch: pytest.MonkeyPatch) -> None:
    from arena_core.batch import batch_physics

    monkeypatch.setattr(batch_physics, "BODY_LAYOUT", None)
    monkeypatch.delenv(batch_loop.ENV, raising=False)
    assert not TrialBatch(1).compiled
    monkeypatch.setenv(batch_loop.ENV, "numba")
    with pytest.raises(RuntimeError, match="layout was not found"):
        TrialBatch(1)
