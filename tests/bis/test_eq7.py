"""Equation 7 on its own: the posterior of a tactic sequence, likelihood times prior over
the normalisation, and how learning about the keeper moves it (``ShapingModel.posterior``).

    P(tau s | rho_t -> TR) = P(rho_t -> TR | tau s) P(tau s) / P(rho_t -> TR)      (7)

with the prior of eq. 8, the likelihood of eqs. 9-10 and the normalisation of eq. 11, on the
hand-built templates of ``small.py`` (region 2 is the one target region; N_S, L_S are not used).
Putting eqs. 8, 9 and 11 into eq. 7, the sum of T^-1 in eq. 8 cancels:

    P(tau s_i | rho_t -> TR) = beta_i^2 S_i T_i^-1 / sum_j beta_j^2 S_j T_j^-1

where S_i = 1/|tau s_i| sum_k gamma^(k-1) P(rho_+1 | rho_-1, tau_k, rho_+1) is eq. 9 without
its beta (beta enters twice, through eq. 8 and through eq. 9). The tests work from this form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.bis.shaping import ShapingModel, ShapingParams, Step
from tests.bis.small import small_templates

# A: tactic 1 from region 0 straight to the target region 2; dt 2.0.
# B: tactic 0 from region 0 to region 1 (dt 1.0), then tactic 2 from region 1 to region 2 (0.5).
A = (Step(1, 0, 2),)
B = (Step(0, 0, 1), Step(2, 1, 2))


def model() -> ShapingModel:
    return ShapingModel(small_templates(), ShapingParams())  # beta 0.1, gamma 0.7, w 0.1


def test_eq7_perfect_control_prefers_the_shorter_sequence() -> None:
    # Both reach the target: beta = 1. T^-1: A 1/2, B 1/1.5 = 2/3; eq. 8 prior A = 0.5 / (7/6)
    # = 3/7, B = (2/3) / (7/6) = 4/7. Eq. 9 under perfect control: A 1/1 * 1 = 1,
    # B 1/2 (1 + 0.7 * 1) = 0.85. Eq. 11: P(rho_t -> TR) = 3/7 * 1 + 4/7 * 0.85 = 6.4/7.
    # Eq. 7: A = (3/7) / (6.4/7) = 3/6.4 = 0.46875, B = 3.4/6.4 = 0.53125.
    m = model()
    post = m.posterior([A, B])
    assert post.tolist() == pytest.approx([0.46875, 0.53125], abs=1e-12)
    # The same numbers in eq. 7's own terms: posterior * normalisation = likelihood * prior.
    prior = m.prior([A, B])
    joint = np.array([m.likelihood(A), m.likelihood(B)]) * prior
    assert prior.tolist() == pytest.approx([3 / 7, 4 / 7], abs=1e-12)
    assert joint.sum() == pytest.approx(6.4 / 7, abs=1e-12)
    assert (post * joint.sum()).tolist() == pytest.approx(joint.tolist(), abs=1e-12)


def x_after(n: int) -> float:
    """P(1 | 0, t0, 1) after n eq. 14 updates in which tactic 0, meant for region 1, ended in 0.

    Each update (w = 0.1, |ISR| = 3): p - 0.05 everywhere, p[0] + 0.15, p[2] clipped at 0,
    so the sum is 1.05 and x' = (x - 0.05) / 1.05, x_0 = 1: x + 1 shrinks by 1.05 a step,
    x_n = 2 / 1.05^n - 1 (while x stays above 0.05).
    """
    return 2.0 / 1.05**n - 1.0


def test_eq7_learning_that_the_keeper_ignores_a_tactic_turns_the_choice() -> None:
    # Only B's first term changes: L_B = 1/2 (x + 0.7). B wins while 4/7 * 1/2 (x + 0.7) > 3/7,
    # i.e. while x > 0.8, i.e. 1.05^n < 2 / 1.8: for n <= 2 updates, and A from n = 3 on.
    # n = 2: x = 0.814059, L_B = 0.757029, B = 4 * 0.757029 / (3 + 4 * 0.757029) = 0.502332.
    # n = 3: x = 0.727675, L_B = 0.713838, B = 2.855351 / 5.855351 = 0.487648, A = 0.512352.
    m = model()
    seen = []
    for n in range(1, 4):
        m.update_reachability(0, 0, 1, 0)
        assert m.reach_prob(1, 0, 0, 1) == pytest.approx(x_after(n), abs=1e-12)
        seen.append(m.posterior([A, B]).tolist())
    assert seen[1] == pytest.approx([1 - 0.502332, 0.502332], abs=1e-6)
    assert seen[2] == pytest.approx([0.512352, 0.487648], abs=1e-6)
    assert [int(np.argmax(p)) for p in seen] == [1, 1, 0]  # eq. 12 follows eq. 7
    choice = m.select([A, B])
    assert choice is not None and choice.sequence == A
    assert choice.posterior == pytest.approx(0.512352, abs=1e-6)
    # The prior never moved: only the likelihood learned.
    assert m.prior([A, B]).tolist() == pytest.approx([3 / 7, 4 / 7], abs=1e-12)


def test_eq7_with_a_zero_normalisation_is_the_prior() -> None:
    # After 15 such updates x_14 = 2 / 1.05^14 - 1 = 0.0101 < 0.05, so x_15 is clipped to 0.
    # C = tactic 0 alone (dt 1) and E = tactic 1 meant for region 1 (dt 2), each made to fail
    # 15 times: both likelihoods are 0, eq. 11 is 0 and eq. 7 is 0/0. The documented choice:
    # the prior, normalised. Neither reaches the target (beta 0.1 each):
    # T^-1 1 and 0.5 -> prior 0.1 * (2/3, 1/3) -> normalised (2/3, 1/3).
    m = model()
    c, e = (Step(0, 0, 1),), (Step(1, 0, 1),)
    assert 0.0 < x_after(14) < 0.05
    for _ in range(15):
        m.update_reachability(0, 0, 1, 0)
        m.update_reachability(0, 1, 1, 0)
    assert m.likelihood(c) == 0.0 and m.likelihood(e) == 0.0
    assert m.prior([c, e]).tolist() == pytest.approx([0.1 * 2 / 3, 0.1 / 3], abs=1e-12)
    assert m.posterior([c, e]).tolist() == pytest.approx([2 / 3, 1 / 3], abs=1e-12)


POOL = [
    A,
    B,
    (Step(0, 0, 1),),  # short of the target: beta 0.1
    (Step(0, 0, 1), Step(3, 1, 1)),  # back to region 1: short of the target
    (Step(0, 0, 1), Step(3, 1, 1), Step(2, 1, 2)),
]


def by_hand(m: ShapingModel, seqs: list[tuple[Step, ...]]) -> list[float]:
    """The closed form above, from the tactics' dt and the RD entries alone."""
    w = []
    for q in seqs:
        beta = 1.0 if q[-1].nxt == 2 else 0.1
        t_inv = 1.0 / sum(small_templates().tactics[s.tactic].dt for s in q)
        lik = sum(0.7**i * m.reach_prob(s.nxt, s.prev, s.tactic, s.nxt) for i, s in enumerate(q))
        w.append(beta * (beta * lik / len(q)) * t_inv)
    total = sum(w)
    return [x / total for x in w]


@settings(max_examples=60, deadline=None)
@given(
    updates=st.lists(
        st.tuples(st.sampled_from([(0, 0, 1), (1, 2, 2), (1, 3, 1), (0, 1, 2)]), st.integers(0, 2)),
        max_size=12,
    ),
    subset=st.sets(st.integers(0, len(POOL) - 1), min_size=1),
)
def test_eq7_is_likelihood_times_prior_normalised(
    updates: list[tuple[tuple[int, int, int], int]], subset: set[int]
) -> None:
    m = model()
    for (rho1, tau, rho2), reached in updates:
        m.update_reachability(rho1, tau, rho2, reached)
    seqs = [POOL[i] for i in sorted(subset)]
    post = m.posterior(seqs)
    assert math.isclose(float(post.sum()), 1.0, abs_tol=1e-12)
    if sum(m.likelihood(q) for q in seqs) > 0:
        assert post.tolist() == pytest.approx(by_hand(m, seqs), abs=1e-12)
        # The prior's own normalisation cancels: a subset's posteriors are the whole pool's,
        # renormalised over the subset.
        whole = m.posterior(POOL)
        if whole[sorted(subset)].sum() > 0:
            part = whole[sorted(subset)] / whole[sorted(subset)].sum()
            assert post.tolist() == pytest.approx(part.tolist(), abs=1e-9)
