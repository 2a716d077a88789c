"""Equations 3 to 14 and Algorithm 1 on the hand-built templates of ``small.py``."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.bis.shaping import ShapingModel, ShapingParams, Step
from tests.bis.small import small_templates


def model(**kw: object) -> ShapingModel:
    return ShapingModel(small_templates(), ShapingParams(**kw))  # type: ignore[arg-type]


def test_eq3_rd_starts_at_perfect_control() -> None:
    m = model()
    assert m.reach(0, 0, 1).tolist() == [0.0, 1.0, 0.0]
    assert m.reach_prob(1, 0, 0, 1) == 1.0
    assert m.reach_prob(2, 0, 0, 1) == 0.0


def test_eq4_log_density_and_argmax() -> None:
    # z = [0.5, 0, ...]. log N = -0.5 (maha + log|Sigma| + 6 log 2 pi), 6 log 2 pi = 11.0273.
    # Region 0 (var 0.01): maha = 0.25 / 0.01 = 25, log|Sigma| = 6 ln 0.01 = -27.6310,
    #   log N = -0.5 (25 - 27.6310 + 11.0273) = -4.1982.
    # Region 1 (var 0.25, mean 1): maha = 0.25 / 0.25 = 1, log|Sigma| = 6 ln 0.25 = -8.3178,
    #   log N = -0.5 (1 - 8.3178 + 11.0273) = -1.8548.  So region 1, though z is halfway.
    m = model()
    z = np.array([0.5, 0, 0, 0, 0, 0])
    lp = m.gauss.log_pdf(z)
    assert lp[0] == pytest.approx(-4.1982, abs=1e-3)
    assert lp[1] == pytest.approx(-1.8548, abs=1e-3)
    assert m.current_region(z) == 1
    # At z = [0.4, ...] region 0 wins: maha 16 gives -0.5 (16 - 16.6037) = +0.302 against
    # region 1's maha 0.36 / 0.25 = 1.44, -0.5 (1.44 + 2.7095) = -2.075.
    assert m.current_region(np.array([0.4, 0, 0, 0, 0, 0])) == 0
    # Vectorised over a batch gives the same answers.
    assert m.gauss.argmax(np.array([[0.5, 0, 0, 0, 0, 0], [0.4, 0, 0, 0, 0, 0]])).tolist() == [1, 0]


def test_eq5_tactic_probabilities_follow_reachability() -> None:
    m = model()
    # Perfect control: each of the 3 diagonal entries is 1, (1/3) * 3 = 1 for both tactics.
    assert m.tactic_weights(0).tolist() == pytest.approx([1.0, 1.0])
    assert m.tactic_probabilities(0).tolist() == pytest.approx([0.5, 0.5])
    # After tactic 0 meant for region 1 reached region 2 (w = 0.1, eq. 14 below):
    # P(1 | 0, t0, 1) = 0.95 / 1.05 = 0.904762; the diagonal sum is 1 + 0.904762 + 1,
    # weight = 2.904762 / 3 = 0.968254; probabilities 0.968254 / 1.968254 = 0.49194, 0.50806.
    m.update_reachability(0, 0, 1, 2)
    assert m.tactic_weights(0).tolist() == pytest.approx([0.968254, 1.0], abs=1e-6)
    assert m.tactic_probabilities(0).tolist() == pytest.approx([0.49194, 0.50806], abs=1e-5)


def test_eq6_iterated_keeper_prediction() -> None:
    m = model()
    keeper = np.zeros(3)
    # Tactic 1: dt 2.0, two segments, each sampled response [0, -0.25, 0]: s' = [0, -0.5, 0].
    assert m.predict_keeper(keeper, 1, np.array([0, 1])).tolist() == [0.0, -0.5, 0.0]
    # Tactic 2: dt 0.5, one segment of half n_bar: 0.5 * [0, -1, 0] = [0, -0.5, 0].
    assert m.predict_keeper(keeper, 2, np.array([0])).tolist() == [0.0, -0.5, 0.0]
    # The paper's literal sum applies the whole response: [0, -1, 0].
    literal = model(partial_segments=False)
    assert literal.predict_keeper(keeper, 2, np.array([0])).tolist() == [0.0, -1.0, 0.0]


SEQ_A = (Step(1, 0, 2),)  # straight to the target, dt 2.0
SEQ_B = (Step(0, 0, 1), Step(2, 1, 2))  # via region 1, dt 1.0 + 0.5
SEQ_C = (Step(0, 0, 1),)  # stops short of a target, dt 1.0


def test_eq8_prior() -> None:
    # T^-1: A 1/2 = 0.5, B 1/1.5 = 0.6667, C 1/1 = 1; sum 2.1667.
    # P(A) = 1 * 0.5 / 2.1667 = 0.23077, P(B) = 0.6667 / 2.1667 = 0.30769,
    # P(C) = beta 0.1 * 1 / 2.1667 = 0.046154.
    prior = model().prior([SEQ_A, SEQ_B, SEQ_C])
    assert prior.tolist() == pytest.approx([0.23077, 0.30769, 0.046154], abs=1e-5)


def test_eq9_eq10_likelihood() -> None:
    m = model()
    # A: 1/1 * 1 = 1. B: 1/2 (1 + 0.7 * 1) = 0.85. C: beta/1 * 1 = 0.1.
    assert m.likelihood(SEQ_A) == pytest.approx(1.0)
    assert m.likelihood(SEQ_B) == pytest.approx(0.85)
    assert m.likelihood(SEQ_C) == pytest.approx(0.1)
    # Eq. 10: B's second tactic is looked up from rho_-1 = region 1 (the first one's rho_+1):
    # lowering P(2 | 1, t2, 2) lowers B's likelihood. After one update towards region 1:
    # P(2 | 1, t2, 2) = 0.95 / 1.05 = 0.904762; B = 1/2 (1 + 0.7 * 0.904762) = 0.816667.
    m.update_reachability(1, 2, 2, 1)
    assert m.likelihood(SEQ_B) == pytest.approx(0.816667, abs=1e-6)
    # The same tactic from region 0 would be a different entry, untouched.
    assert m.reach_prob(2, 0, 2, 2) == 1.0


def test_eq11_eq12_posterior_and_selection() -> None:
    # Joint: A 1 * 0.23077 = 0.23077, B 0.85 * 0.30769 = 0.26154, C 0.1 * 0.046154 = 0.0046154.
    # Z = 0.49692 (eq. 11); posterior A 0.46440, B 0.52632, C 0.009288; argmax B (eq. 12).
    m = model()
    post = m.posterior([SEQ_A, SEQ_B, SEQ_C])
    assert post.tolist() == pytest.approx([0.46440, 0.52632, 0.009288], abs=1e-4)
    choice = m.select([SEQ_A, SEQ_B, SEQ_C])
    assert choice is not None
    assert choice.sequence == SEQ_B and choice.reaches_target and not choice.fallback
    assert choice.posterior == pytest.approx(0.52632, abs=1e-4)


def test_fallback_when_no_sequence_reaches_a_target() -> None:
    m = model()
    # Region 1 is one tactic from the target; region 0 two. Both sequences fall short.
    short_of = (Step(3, 1, 1),)
    back = (Step(0, 0, 0),)
    choice = m.select([back, short_of])
    assert choice is not None and choice.fallback
    assert choice.sequence == short_of
    assert m.hops.tolist() == [2.0, 1.0, 0.0]


def test_eq13_responses_bounded_oldest_replaced() -> None:
    # The literal eq. 13, each segment scaled on its own (merging: test_measurement.py).
    m = model(merge_short=False)
    pi = math.pi
    poses = [np.array(p) for p in ([0, 0, pi], [0, 0.1, pi], [0, 0.3, pi], [0, 0.35, pi])]
    # Segments of 1, 1 and 0.5 s: m = [0, 0.1, 0], [0, 0.2, 0], and 0.05 per 0.5 s = [0, 0.1, 0].
    m.update_responses(1, poses, [0.0, 1.0, 2.0, 2.5])
    got = m.responses[1].cache
    # Bound m = 4: the two initial responses plus three new, the oldest initial one dropped.
    np.testing.assert_allclose(
        got, [[0, -0.25, 0], [0, 0.1, 0], [0, 0.2, 0], [0, 0.1, 0]], atol=1e-12
    )
    m.update_responses(2, poses[:2], [0.0, 1.0])  # bound 1: replaced
    np.testing.assert_allclose(m.responses[2].cache, [[0, 0.1, 0]], atol=1e-12)


def test_eq14_reachability_update_and_normalisation() -> None:
    m = model()
    # R = 3, w = 0.1: [0, 1, 0] -> +0.1 at region 2, -0.05 elsewhere: [-0.05, 0.95, 0.1];
    # clipped [0, 0.95, 0.1], normalised by 1.05: [0, 0.904762, 0.095238].
    m.update_reachability(0, 0, 1, 2)
    assert m.reach(0, 0, 1).tolist() == pytest.approx([0, 0.904762, 0.095238], abs=1e-6)
    # Again, reaching the intended region 1: [-0.05, 1.004762, 0.045238] -> clip, / 1.05:
    # [0, 0.956916, 0.043084].
    m.update_reachability(0, 0, 1, 1)
    assert m.reach(0, 0, 1).tolist() == pytest.approx([0, 0.956916, 0.043084], abs=1e-6)


def test_no_update_variant_keeps_beliefs() -> None:
    m = model(learn=False)
    m.update_reachability(0, 0, 1, 2)
    m.update_responses(2, [np.zeros(3), np.ones(3)], [0.0, 1.0])
    assert m.rd == {} and m.responses[2].cache.tolist() == [[0, -1.0, 0]]


def test_algorithm1_from_region0() -> None:
    m = model()
    seqs = m.sample(np.zeros(6), np.random.default_rng(3))
    assert len(seqs) == 20
    for q in seqs:
        # Eq. 10's chain: each tactic is invoked from the previous one's expected region.
        assert q[0].prev == 0
        assert all(b.prev == a.nxt for a, b in itertools.pairwise(q))
        # Sampling stops at the first target region.
        assert all(not m.is_target[s.nxt] for s in q[:-1])
    assert {q[0].tactic for q in seqs} == {0, 1}


@settings(max_examples=30, deadline=None)
@given(n_s=st.integers(1, 25), l_s=st.integers(1, 12), seed=st.integers(0, 10_000))
def test_algorithm1_bounds(n_s: int, l_s: int, seed: int) -> None:
    m = ShapingModel(small_templates(), ShapingParams(n_s=n_s, l_s=l_s))
    # Start in region 1, whose tactic 3 loops back to it: sequences can run to L_S.
    seqs = m.sample(np.array([1.0, 0, 0, 0, 0, 0]), np.random.default_rng(seed))
    assert len(seqs) == n_s
    assert all(1 <= len(q) <= l_s for q in seqs)
    assert sum(len(q) for q in seqs) <= n_s * l_s
    for q in seqs:
        assert m.is_target[q[-1].nxt] or len(q) == l_s


def test_sampling_is_deterministic_with_a_seed() -> None:
    z = np.array([1.0, 0, 0, 0, 0, 0])
    a = model().sample(z, np.random.default_rng(11))
    b = model().sample(z, np.random.default_rng(11))
    assert a == b


@settings(max_examples=50, deadline=None)
@given(
    updates=st.lists(
        st.tuples(st.integers(0, 1), st.integers(0, 3), st.integers(0, 2), st.integers(0, 2)),
        min_size=1,
        max_size=40,
    ),
    w=st.floats(0.01, 0.99),
)
def test_rd_stays_a_distribution(updates: list[tuple[int, int, int, int]], w: float) -> None:
    m = model(w=w)
    for rho_i, tau, rho_p, rho_c in updates:
        m.update_reachability(rho_i, tau, rho_p, rho_c)
        for p in m.rd.values():
            assert np.all(p >= 0.0)
            assert p.sum() == pytest.approx(1.0)
        # Eq. 5 weights are averages of probabilities: within [0, 1].
        for r in (0, 1):
            wts = m.tactic_weights(r)
            assert np.all(wts >= 0.0) and np.all(wts <= 1.0 + 1e-12)


def test_params_are_validated() -> None:
    with pytest.raises(ValueError):
        ShapingParams(w=1.5)
    with pytest.raises(ValueError):
        ShapingParams(n_s=0)
    assert ShapingParams() == ShapingParams(20, 10, 0.1, 0.7, 0.1, 1)


def test_descend_along_the_tactic_graph() -> None:
    m = model()
    # Region 0: tactics 0 (to striker [1, 0, 0]: region 1) and 1 (to [2, 0, 0.2]
    # with the keeper at 0: region 1 again, as N(.|region 2) puts y' = 0 five
    # standard deviations off). Both reach hops 1 < hops[0] = 2; the shorter
    # (tactic 0, dt 1.0 against 2.0) is taken.
    assert m.descend(0) == Step(0, 0, 1)
    # Region 1: tactic 2's recorded target is in the target region (hops 0).
    assert m.descend(1) == Step(2, 1, 2)
    # The target region holds no tactics.
    assert m.descend(2) is None


def test_nearest_shaping_region_and_sampling_from_it() -> None:
    m = model()
    z = np.array([2.0, 0.0, 0.2, 0.0, -0.5, 0.0])  # the target region's mean
    assert m.current_region(z) == 2
    # log N(z | region 1) = -3 log(2 pi 0.25) - (1 + 0.04 + 0.25) / 0.5, far above region 0's.
    assert m.nearest_shaping_region(z) == 1
    assert m.sample(z, np.random.default_rng(0)) == [()] * m.params.n_s
    seqs = m.sample(z, np.random.default_rng(0), start=1)
    assert all(q and q[0].prev == 1 for q in seqs)
