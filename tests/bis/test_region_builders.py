"""Equation 2's region builders, worked by hand: ``shaping_regions`` (ISR from the tactics'
input states), ``final_target_regions`` (TR from the last tactics' target states) and
``with_targets`` (which of them equation 15 makes targets).

The paper (section 3.2.2): rho = <mu, Sigma, {tau}> (2); tactics are grouped so that any two
in a group have input states closer than delta; a group's mu and Sigma are the mean and
covariance of its input states; "the target states of the last tactics are similarly clustered
to obtain the set of target regions". Here d(.,.) divides each coordinate by SCALES (0.10 m for
the four positions, 0.15 rad for the striker's heading, 0.50 rad for the keeper's), delta = 1.5,
and Sigma is the covariance over n (the maximum-likelihood one) plus (0.5 * SCALES)^2 on the
diagonal: [0.0025, 0.0025, 0.005625, 0.0025, 0.0025, 0.0625]. Joint states are in the field
frame [x, y, theta, x', y', theta'], the keeper facing the striker (theta' = pi).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.bis.regions import Region, final_target_regions, shaping_regions, with_targets
from agents.bis.tactics import Tactic

PI = math.pi
MARK = (3.2, 0.0)
REG = np.array([0.0025, 0.0025, 0.005625, 0.0025, 0.0025, 0.0625])
FAR = [1.0, 1.0, 0.0, 4.3, 0.0, PI]  # the target of a tactic that is not a demo's last


def tactic(input_state: list[float], target: list[float], last: bool = False) -> Tactic:
    return Tactic(
        np.array(input_state), np.array(target), np.zeros(3), 1.0, np.zeros((1, 3)), 2, 0, last
    )


TACTICS = [
    # 0-2: one group. d(0,1) = 0.1/0.1 = 1, d(0,2) = 1, d(1,2) = sqrt(1 + 1) = 1.414 < 1.5.
    tactic([3.0, 0.0, 0.3, 4.3, -0.2, PI], FAR),
    tactic([3.1, 0.0, 0.3, 4.3, -0.2, PI], FAR),
    tactic([3.0, 0.1, 0.3, 4.3, -0.2, PI], [3.1, 0.05, 0.3, 4.3, -0.2, PI], last=True),
    # 3-4: one group only because the keeper's heading is measured from pi: -pi + 0.25 is
    # 0.25 rad from pi, d = 0.25 / 0.5 = 0.5 (in raw field angles it is 6.03 rad: d = 12).
    tactic([2.5, 0.0, 0.0, 4.3, 0.0, PI], FAR),
    tactic([2.5, 0.0, 0.0, 4.3, 0.0, -PI + 0.25], [3.15, 0.0, 0.3, 4.3, -0.25, PI], last=True),
    # 5 and 6: alone (10 position scales from everything else).
    tactic([2.0, 0.5, 0.0, 4.3, 0.0, PI], [3.1, 0.0, -0.3, 4.3, -0.2, PI], last=True),
    tactic([2.0, -0.5, 0.0, 4.3, 0.0, PI], [2.98, 0.0, 0.3, 4.3, -0.3, PI], last=True),
]


def by_tactics(regions: list[Region]) -> dict[tuple[int, ...], Region]:
    return {r.tactics: r for r in regions}


def test_eq2_shaping_regions_group_the_input_states() -> None:
    isr = shaping_regions(TACTICS)
    groups = by_tactics(isr)
    assert sorted(groups) == [(0, 1, 2), (3, 4), (5,), (6,)]
    assert not any(r.target for r in isr)
    # Group (0, 1, 2): x = 3.0, 3.1, 3.0 and y = 0, 0, 0.1. mu = [3.03333, 0.03333, 0.3, 4.3,
    # -0.2, 0] (theta' = pi measured from pi is 0). Deviations of x: (-1, 2, -1)/30, of y:
    # (-1, -1, 2)/30: var x = var y = 6/900 / 3 = 1/450; cov(x, y) = (1 - 2 - 2)/900 / 3 = -1/900.
    g = groups[(0, 1, 2)]
    assert g.mean.tolist() == pytest.approx([3.1 - 0.2 / 3, 0.1 / 3, 0.3, 4.3, -0.2, 0.0])
    want = np.diag(REG)
    want[0, 0] += 1 / 450
    want[1, 1] += 1 / 450
    want[0, 1] = want[1, 0] = -1 / 900
    assert g.cov.ravel().tolist() == pytest.approx(want.ravel().tolist(), abs=1e-12)
    # Group (3, 4): theta' - pi = 0 and 0.25: mean 0.125, variance 0.125^2 = 0.015625,
    # so Sigma[5, 5] = 0.015625 + 0.0625 = 0.078125; nothing else varies.
    g = groups[(3, 4)]
    assert g.mean.tolist() == pytest.approx([2.5, 0.0, 0.0, 4.3, 0.0, 0.125])
    want = np.diag(REG)
    want[5, 5] = 0.078125
    assert g.cov.ravel().tolist() == pytest.approx(want.ravel().tolist(), abs=1e-12)
    # A tactic alone: its own input state, the regularisation alone (a proper normal).
    g = groups[(5,)]
    assert g.mean.tolist() == pytest.approx([2.0, 0.5, 0.0, 4.3, 0.0, 0.0])
    assert g.cov.ravel().tolist() == pytest.approx(np.diag(REG).ravel().tolist(), abs=1e-12)


def test_eq2_any_two_tactics_of_a_group_are_closer_than_delta() -> None:
    # Along x with unit scales and delta 1.5: a = 0, b = 0.9, c = 2.0. Chained, every neighbour
    # is within 1.5 (0.9, 1.1), but a and c are 2.0 apart, so they can never share a group:
    # a and b merge first (0.9 < 1.1); {a, b} to c is max(2.0, 1.1) = 2.0 >= 1.5.
    ones = np.ones(6)
    chain = [tactic([x, 0, 0, 0, 0, PI], FAR) for x in (0.0, 0.9, 2.0)]
    assert sorted(r.tactics for r in shaping_regions(chain, 1.5, ones)) == [(0, 1), (2,)]
    # "Closer than delta" is strict: exactly delta apart is two groups, just under is one.
    pair = [tactic([x, 0, 0, 0, 0, PI], FAR) for x in (0.0, 1.5)]
    assert len(shaping_regions(pair, 1.5, ones)) == 2
    pair = [tactic([x, 0, 0, 0, 0, PI], FAR) for x in (0.0, 1.499)]
    assert len(shaping_regions(pair, 1.5, ones)) == 1


def finals_by_mean_x() -> list[Region]:
    return sorted(final_target_regions(TACTICS), key=lambda r: float(r.mean[0]))


def test_final_target_regions_cluster_the_last_tactics_target_states() -> None:
    # Last tactics 2, 4, 5, 6; the FAR targets of 0, 1, 3 are not theirs and make no region.
    # Targets of 2 [3.1, 0.05, 0.3, ., -0.2] and 4 [3.15, 0, 0.3, ., -0.25]: d = sqrt(3 * 0.5^2)
    # = 0.866, one cluster. 5 faces -0.3: 0.6 / 0.15 = 4 from them. 6 at x 2.98: from 2,
    # sqrt(1.2^2 + 0.5^2 + 1.0^2) = 1.64; from 4, 1.7 in x alone. Three clusters.
    six, five, two_four = finals_by_mean_x()  # mean x 2.98, 3.1, 3.125
    assert all(r.tactics == () and not r.target for r in (six, two_four, five))
    # {2, 4}: mu = [3.125, 0.025, 0.3, 4.3, -0.225, 0]; deviations of x, y, y' are +-0.025:
    # x (-, +), y (+, -), y' (+, -) for (2, 4), so each variance is 0.000625, cov(x, y) =
    # cov(x, y') = -0.000625 and cov(y, y') = +0.000625.
    assert two_four.mean.tolist() == pytest.approx([3.125, 0.025, 0.3, 4.3, -0.225, 0.0])
    v = 0.000625
    want = np.diag(REG)
    for i in (0, 1, 4):
        want[i, i] += v
    want[0, 1] = want[1, 0] = want[0, 4] = want[4, 0] = -v
    want[1, 4] = want[4, 1] = v
    assert two_four.cov.ravel().tolist() == pytest.approx(want.ravel().tolist(), abs=1e-12)
    assert five.mean.tolist() == pytest.approx([3.1, 0.0, -0.3, 4.3, -0.2, 0.0])
    assert six.mean.tolist() == pytest.approx([2.98, 0.0, 0.3, 4.3, -0.3, 0.0])


def test_with_targets_marks_the_final_clusters_that_satisfy_eq15() -> None:
    isr = shaping_regions(TACTICS)
    finals = finals_by_mean_x()
    # Equation 15 against the mark (3.2, 0), reach 0.2525 m (the default foot reach):
    #   {2, 4}: d = hypot(0.075, 0.025) = 0.079, theta y' = 0.3 * -0.225 < 0: a target;
    #   {5}: d = 0.1 but theta y' = -0.3 * -0.2 = +0.06 (keeper on the side it faces): not;
    #   {6}: d = 0.22 < 0.2525, theta y' = 0.3 * -0.3 < 0: a target, but not with the
    #   paper's 190 mm.
    # The ISR group (0, 1, 2) satisfies eq. 15 too (d = hypot(0.1667, 0.0333) = 0.17,
    # 0.3 * -0.2 < 0), yet a shaping region is never a target: TR is the final clusters.
    out = with_targets(isr, finals, MARK, 0.2525)
    assert [r.tactics for r in out[: len(isr)]] == [r.tactics for r in isr]
    assert [r.target for r in out] == [False] * 4 + [True, False, True]  # {6}, {5}, {2, 4}
    assert [float(r.mean[0]) for r in out[4:]] == pytest.approx([2.98, 3.1, 3.125])
    assert all(np.array_equal(a.mean, b.mean) for a, b in zip(out, [*isr, *finals], strict=True))
    paper = with_targets(isr, finals, MARK, 0.19)
    assert [r.target for r in paper[4:]] == [False, False, True]
