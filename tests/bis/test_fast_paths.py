"""The decision's fast paths give the same numbers as the plain ones, bit for bit (issue 21).

Each fast path (docs/bis.md, "Speed": eq. 4 with the striker share precomputed,
Algorithm 1's per-pass target test, eqs. 8-11 on padded arrays, the lined-up
check) is compared with the general code it stands in for, on seeded inputs
that reach every branch (keepers beyond target regions' floors, lined-up and
open shots, a keeper believed not to dive, learned reachability entries).
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.bis.shaping import ShapingModel, ShapingParams, Step
from agents.bis.templates import load_default


@pytest.fixture(scope="module")
def model() -> ShapingModel:
    return ShapingModel(load_default())


def _passes(m: ShapingModel, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """States as Algorithm 1 makes them: a tactic's target striker pose, a keeper near it."""
    lined = np.flatnonzero(m._shot_tactics)
    tau = np.where(rng.random(n) < 0.5, rng.choice(lined, n), rng.integers(len(m.dt), size=n))
    keeper = np.column_stack(
        [rng.normal(3.2, 0.1, n), rng.uniform(-0.6, 0.6, n), rng.normal(0.0, 0.3, n)]
    )
    return np.concatenate((m._target_striker[tau], keeper), axis=1), tau


def test_the_whitening_is_lower_triangular(model: ShapingModel) -> None:
    assert model.gauss.split


def test_eq4_given_the_striker_share_is_eq4(model: ShapingModel) -> None:
    rng = np.random.default_rng(21)
    g = model.gauss
    beyond = 0
    for n in (2, 3, 7, 20):
        for _ in range(50):
            states, tau = _passes(model, rng, n)
            fast = g.log_pdf_given(states, model._tactic_sq[tau])
            assert fast.tobytes() == g.log_pdf(states).tobytes()
            beyond += int(np.count_nonzero(g.beyond(states[:, 4])[:, g.one_sided]))
    assert beyond > 0  # the one-sided correction was exercised


@pytest.mark.parametrize("dive", [1.0, 0.4])
def test_the_pass_target_test_is_locate_many(model: ShapingModel, dive: float) -> None:
    rng = np.random.default_rng(5)
    model.dive_belief = dive
    opened = 0
    try:
        for n in (1, 2, 20):
            for _ in range(60):
                states, tau = _passes(model, rng, n)
                fast = model._locate_pass(states, tau)
                plain = model._locate_many(states, tau)
                assert fast.tolist() == plain.tolist()
                opened += int(np.count_nonzero(model.is_target[fast]))
    finally:
        model.dive_belief = 1.0
    assert opened > 0  # some predicted states were open shots


def test_eqs_8_to_11_on_arrays_are_the_posterior() -> None:
    m = ShapingModel(load_default())
    rng = np.random.default_rng(8)
    z = np.array([r.mean for r in m.templates.regions])[3]
    for k in range(40):
        seqs = [q for q in m.sample(z + rng.normal(0.0, 0.1, 6), rng) if q]
        if not seqs:
            continue
        post, reaching = m._posterior_fast(seqs)
        assert post.tobytes() == m.posterior(seqs).tobytes()
        assert reaching == any(m.is_target[q[-1].nxt] for q in seqs)
        s: Step = seqs[0][0]  # learned entries: rd is no longer empty
        m.update_reachability(s.prev, s.tactic, s.nxt, int(rng.integers(m.n_regions)))
        if k == 0:
            assert m.rd


def test_is_lined_is_terms_lined(model: ShapingModel) -> None:
    shot = model.shot
    rng = np.random.default_rng(3)
    theta = rng.uniform(-1.2, 1.2, 4000)
    r, a = rng.uniform(0.0, 0.1, 4000), rng.uniform(0.0, 2 * np.pi, 4000)
    x = shot.mark_x - shot.spot_d * np.cos(theta) + r * np.cos(a)
    y = shot.mark_y - shot.spot_d * np.sin(theta) + r * np.sin(a)
    poses = np.column_stack([x, y, theta])
    lined = [shot.is_lined(p) for p in poses]
    assert lined == shot.terms(poses).lined.tolist()
    assert 0 < sum(lined) < len(lined)


def _same_sequences(m: ShapingModel, zs: np.ndarray, seed: int, start: int | None = None) -> int:
    """sample == sample_plain for each state, same seeds; returns how many steps were compared."""
    steps = 0
    for i, z in enumerate(zs):
        fast = m.sample(z, np.random.default_rng([seed, i]), start)
        plain = m.sample_plain(z, np.random.default_rng([seed, i]), start)
        assert fast == plain
        assert all(type(s) is Step for q in fast for s in q)
        steps += sum(len(q) for q in fast)
    return steps


def _states(m: ShapingModel, rng: np.random.Generator, n: int) -> np.ndarray:
    """Joint states near the regions' means (shaping and target regions alike)."""
    means = np.array([r.mean for r in m.templates.regions])
    return means[rng.integers(len(means), size=n)] + rng.normal(0.0, 0.08, (n, 6))


@pytest.mark.parametrize("dive", [1.0, 0.4])
def test_the_pass_sampler_makes_the_plain_sequences(dive: float) -> None:
    """Algorithm 1's fused passes (agents/bis/sampling.py) against the general code,
    through the belief updates that change their tables: eq. 14's reachability (the
    tactic CDFs), eq. 13's responses (their counts), the reach gain (the walk) and a
    keeper believed not to dive (the body's edges)."""
    m = ShapingModel(load_default())
    assert m._sampler.supports
    rng = np.random.default_rng(21)
    m.dive_belief = dive
    full = 0
    for round_ in range(4):
        zs = _states(m, rng, 25)
        assert _same_sequences(m, zs, round_) > 0
        full += sum(
            max(len(q) for q in m.sample(z, np.random.default_rng(i))) == m.params.l_s
            for i, z in enumerate(zs)
        )
        for z in zs[:5]:  # learn something that every table reads
            seqs = [q for q in m.sample(z, rng) if q]
            if not seqs:
                continue  # a state in a target region
            s = seqs[0][0]
            m.update_reachability(s.prev, s.tactic, s.nxt, int(rng.integers(m.n_regions)))
            poses = [np.array([3.2, 0.0, 0.0]), np.array([3.2, rng.normal(0, 0.2), 0.1])]
            m.update_responses(s.tactic, poses, [0.0, 1.0])
    assert m.rd and m.mobility != 1.0  # the updates happened
    assert full > 0  # some decisions ran every pass (the slow tail)


def test_the_pass_sampler_from_a_given_start_and_without_the_open_shot() -> None:
    m = ShapingModel(load_default())
    rng = np.random.default_rng(4)
    zs = _states(m, rng, 20)
    shaping = int(np.flatnonzero(m._extendable)[0])
    assert _same_sequences(m, zs, 1, start=shaping) > 0
    target = int(np.flatnonzero(m.is_target)[0])  # no sequence from a target region
    assert _same_sequences(m, zs[:3], 2, start=target) == 0
    m._open = False
    assert _same_sequences(m, zs, 3) > 0


def test_the_plain_sampler_serves_what_the_pass_sampler_does_not() -> None:
    one = ShapingModel(load_default(), ShapingParams(n_s=1))
    assert not one._sampler.supports  # one row: eq. 4's product would round differently
    z = _states(one, np.random.default_rng(0), 1)[0]
    a = one.sample(z, np.random.default_rng(5))
    assert a == one.sample_plain(z, np.random.default_rng(5)) and len(a) == 1
    two_sided = ShapingModel(load_default(), ShapingParams(one_sided=False))
    assert two_sided._sampler.supports and not two_sided._sampler.has_os
    assert _same_sequences(two_sided, _states(two_sided, np.random.default_rng(6), 20), 4) > 0
