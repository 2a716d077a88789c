"""The batched core (arena_core.batch) against the scalar one (PenaltyTrial), row for row."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from agents.batched import batched
from agents.registry import make_agent
from arena_core.batch import (
    BatchPlayed,
    SetJob,
    TrialBatch,
    noise_block,
    play_sets,
    sanitize_actions,
)
from arena_core.rollout import PlayedTrial, iter_set
from arena_core.sensing import Sensor
from arena_core.trial import PenaltyTrial
from arena_core.types import Action, Outcome, Role, SensingConfig, TrialConfig, sanitize_action


def _canonical(trace: object, result: object) -> str:
    """A trace and result as trace_hashes.py sees them: JSON, so 1 and 1.0 differ."""
    return json.dumps([trace.to_json(), result.to_json()])  # type: ignore[attr-defined]


def _same(ref: list[PlayedTrial], got: list[PlayedTrial]) -> None:
    assert len(ref) == len(got)
    for i, (a, b) in enumerate(zip(ref, got, strict=True)):
        assert b.trace is not None
        assert _canonical(a.trace, a.result) == _canonical(b.trace, b.result), f"trial {i}"


def _random_action(rng: np.random.Generator, role: Role) -> np.ndarray:
    """Walks of every size (some past the ellipse, some outside [-1, 1]), kicks, dives."""
    a = np.zeros(5)
    a[:3] = rng.uniform(-1.3, 1.3, 3)
    if rng.random() < 0.02:
        a[rng.integers(0, 3)] = math.nan
    if role is Role.STRIKER:
        a[3] = float(rng.random() < 0.08)
    elif rng.random() < 0.01:
        a[4] = rng.choice([-1.0, 1.0])
    return a


def _as_action(a: np.ndarray) -> Action:
    return Action(float(a[0]), float(a[1]), float(a[2]), bool(a[3]), float(a[4]))  # type: ignore[arg-type]


CONFIGS = {
    "default": TrialConfig(time_limit_s=10.0),
    "keeper exact": TrialConfig(
        time_limit_s=10.0, keeper_sensing=SensingConfig(full_visibility=True)
    ),
    "delays differ": TrialConfig(
        time_limit_s=10.0,
        striker_sensing=SensingConfig(opponent_delay_s=0.5),
        keeper_sensing=SensingConfig(opponent_delay_s=0.0),
    ),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_replayed_actions_give_penalty_trials_traces(name: str) -> None:
    """8 slots, trials restarted as they end (24 in all): every trace, event and result
    is PenaltyTrial's for the same seed and the same actions: random, partly invalid
    ones (kicks out of reach, dives, timeouts) for even trials, a scalar feint-HAG
    set's for odd ones (goals and saves at many ticks)."""
    config = CONFIGS[name]
    n, total = 8, 24
    recorded = list(iter_set(make_agent("feint"), make_agent("hag"), total // 2, 9, config))
    seeds = [1000 + i if i % 2 == 0 else recorded[i // 2].result.seed for i in range(total)]
    batch = TrialBatch(n, config)
    rngs: dict[int, np.random.Generator] = {}
    actions: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
    slot_trial: dict[int, int] = {}
    started = 0
    done: dict[int, BatchPlayed] = {}
    while len(done) < total:
        for slot in batch.free_slots():
            if started < total:
                batch.start(slot, seeds[started], started)
                rngs[started] = np.random.default_rng(started)
                actions[started] = []
                slot_trial[slot] = started
                started += 1
        sa, ka = np.zeros((n, 5)), np.zeros((n, 5))
        batch.observations()
        for slot in np.flatnonzero(batch.active).tolist():
            i = slot_trial[slot]
            if i % 2 == 0:
                sa[slot] = _random_action(rngs[i], Role.STRIKER)
                ka[slot] = _random_action(rngs[i], Role.KEEPER)
            else:
                trace = recorded[i // 2].trace
                tick = int(batch.tick[slot])
                sa[slot] = trace.actions("striker")[tick]
                ka[slot] = trace.actions("keeper")[tick]
            actions[i].append((sa[slot].copy(), ka[slot].copy()))
        for played in batch.step(sa, ka):
            done[played.result.index] = played
    lengths, outcomes = set(), set()
    for i in range(total):
        trial = PenaltyTrial(config, seeds[i], i)
        for a, b in actions[i]:
            trial.step(_as_action(a), _as_action(b))
        assert trial.done
        got = done[i]
        assert got.trace is not None
        assert _canonical(trial.trace, trial.result()) == _canonical(got.trace, got.result)
        lengths.add(trial.trace.ticks)
        outcomes.add(trial.outcome)
    assert len(lengths) > 8  # trials ended at many different ticks
    assert {Outcome.TIMEOUT, Outcome.GOAL} <= outcomes


def _batched_set(striker: str, keeper: str, trials: int, seed: int) -> SetJob:
    s, k = make_agent(striker, Role.STRIKER), make_agent(keeper, Role.KEEPER)
    bs, bk = batched(s), batched(k)
    return SetJob(bs or s, bk or k, trials, seed)


@pytest.mark.parametrize("striker", ["feint", "corner"])
def test_batched_agents_play_the_scalar_sets(striker: str) -> None:
    """64 trials (64 seeds) of a batchable pairing in 16 slots: the scalar set's traces."""
    ref = list(iter_set(make_agent(striker, Role.STRIKER), make_agent("hag", Role.KEEPER), 64, 3))
    job = _batched_set(striker, "hag", 64, 3)
    assert job.capacity > 1
    got = play_sets([job], 16)[0]
    _same(ref, got)
    assert len({p.trace.ticks for p in ref}) > 20


def test_a_batch_mixes_sets_and_scalar_agents() -> None:
    """Batched feint and corner sets beside random's (scalar: one trial at a time) and a
    set whose keeper has no batched form: each as its scalar set, outcomes mixed."""
    config = TrialConfig(time_limit_s=6.0)
    pairings = [("feint", "hag", 40, 1), ("random", "hag", 6, 2), ("corner", "keeper-still", 5, 4)]
    jobs = [_batched_set(s, k, n, seed) for s, k, n, seed in pairings]
    assert [j.capacity > 1 for j in jobs] == [True, False, False]
    got = play_sets(jobs, 8, config)
    outcomes = set()
    for (s, k, n, seed), played in zip(pairings, got, strict=True):
        ref = list(
            iter_set(make_agent(s, Role.STRIKER), make_agent(k, Role.KEEPER), n, seed, config)
        )
        _same(ref, played)
        outcomes |= {p.result.outcome for p in played}
    assert {Outcome.GOAL, Outcome.SAVED, Outcome.TIMEOUT} <= outcomes


def test_sets_that_share_their_agents_play_as_their_own() -> None:
    """Four feint-HAG sets on one shared pair of batched agents (``PerSet``: each set its
    own generator, one act a tick for all): each set's traces are its scalar set's."""
    from agents.batched import PerSet

    s, k = batched(make_agent("feint")), batched(make_agent("hag"))
    assert s is not None and k is not None
    seeds = [3, 8, 21, 40]
    jobs = [SetJob(PerSet(s), PerSet(k), 6, seed) for seed in seeds]
    got = play_sets(jobs, 16)
    for seed, played in zip(seeds, got, strict=True):
        _same(list(iter_set(make_agent("feint"), make_agent("hag"), 6, seed)), played)


def test_results_without_traces_are_the_same() -> None:
    job = _batched_set("feint", "hag", 24, 5)
    with_traces = play_sets([job], 8)[0]
    job = _batched_set("feint", "hag", 24, 5)
    without = play_sets([job], 8, keep_traces=False)[0]
    assert [p.result for p in without] == [p.result for p in with_traces]
    assert all(p.trace is None for p in without)


def test_batched_policy_plays_as_the_scalar_policy() -> None:
    from agents.policy import PolicyAgent

    def scalar(obs: np.ndarray) -> np.ndarray:
        return np.array([0.5, 0.2 * obs[1], -0.3, 1.0 if obs[12] > 1.0 else 0.0])

    def vector(obs: np.ndarray) -> np.ndarray:
        n = obs.shape[0]
        return np.stack(
            [
                np.full(n, 0.5),
                0.2 * obs[:, 1],
                np.full(n, -0.3),
                np.where(obs[:, 12] > 1.0, 1.0, 0.0),
            ],
            axis=1,
        )

    vector.batched = True  # type: ignore[attr-defined]
    config = TrialConfig(time_limit_s=3.0)
    ref = list(iter_set(PolicyAgent("p", scalar), make_agent("hag", Role.KEEPER), 6, 0, config))
    b = batched(PolicyAgent("p", vector))
    assert b is not None and batched(PolicyAgent("p", scalar)) is None
    got = play_sets([SetJob(b, batched(make_agent("hag", Role.KEEPER)), 6, 0)], 4, config)[0]
    _same(ref, got)


def test_sanitize_actions_is_sanitize_action() -> None:
    rows = [
        [0.5, -0.25, 1.0, 0.0, 0.0],
        [2.0, -3.0, math.inf, 1.0, 1.0],
        [math.nan, -math.inf, -0.0, 0.3, -1.0],
        [0.1, 0.2, 0.3, math.nan, 0.5],
        [-1.0, 1.0, -1.5, -2.0, -0.0],
    ]
    out = sanitize_actions(np.array(rows))
    for row, got in zip(rows, out.tolist(), strict=True):
        a = sanitize_action(tuple(row))  # type: ignore[arg-type]
        want = [a.dx, a.dy, a.dtheta, 1.0 if a.kick else 0.0, float(a.dive)]
        assert [repr(v) for v in got] == [repr(v) for v in want]
    # by hand: clamped, non-finite walks 0, NaN presses kick, only +-1 dives
    assert out[1].tolist() == [1.0, -1.0, 0.0, 1.0, 1.0]
    assert out[3].tolist() == [0.1, 0.2, 0.3, 1.0, 0.0]
    with pytest.raises(ValueError, match=r"\(n, 5\)"):
        sanitize_actions(np.zeros((3, 4)))


def test_noise_blocks_are_the_sensors() -> None:
    cfg = SensingConfig()
    sensor = Sensor(cfg, 0.02, np.random.default_rng(7))
    rng = np.random.default_rng(7)
    state = None
    for _ in range(3):
        sensor._draw_block()
        block, state = noise_block(rng, state, sensor._a, sensor._sigma, sensor._white_scale)
        assert block.ravel().tolist() == sensor._block


def test_bad_use_is_refused() -> None:
    with pytest.raises(ValueError, match="at least one slot"):
        TrialBatch(0)
    batch = TrialBatch(2)
    batch.start(0, 1)
    with pytest.raises(ValueError, match="slot 0 is playing"):
        batch.start(0, 2)
    with pytest.raises(ValueError, match="no trial"):
        batch.annotate(1, [])
    with pytest.raises(ValueError, match="0 or more trials"):
        play_sets([_batched_set("feint", "hag", -1, 0)], 2)
    with pytest.raises(ValueError):
        TrialBatch(2, dataclasses.replace(TrialConfig(), control_dt=0.0))


def test_the_chipmunk_calls_path_plays_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without the probed body layout the batch reads and writes through chipmunk's calls."""
    import arena_core.batch.batch_physics as batch_module

    monkeypatch.setattr(batch_module, "BODY_LAYOUT", None)
    ref = list(iter_set(make_agent("feint", Role.STRIKER), make_agent("hag", Role.KEEPER), 8, 6))
    got = play_sets([_batched_set("feint", "hag", 8, 6)], 4)[0]
    _same(ref, got)
