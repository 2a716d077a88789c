"""Issue 13: the one-sided target-region test, one definition for eq. 4, Algorithm 1, the kick.

Hand-checked on tests/bis/small.py. Region 2 (target) has mean y' = -0.5 and
variance 0.01 per axis (log-normaliser 8.30); region 1 has mean
[1, 0, 0, 0, 0, 0] and variance 0.25 (log-normaliser -1.355).

At z = [2, 0, 0.2, 0, -1.2, 0] (the keeper 0.7 m further out than region 2's):
  full Gaussian: region 2: 8.30 - 0.5 * 0.49 / 0.01 = -16.2;
                 region 1: -1.355 - 0.5 * (1 + 0.04 + 1.44) / 0.25 = -6.31 -> region 1;
  one-sided:     region 2 counts y' as its mean: 8.30 -> region 2, in the target.
At y' = -0.45 (nearer the centre than region 2's keepers): region 2 still wins
eq. 4 (8.30 - 0.125), but its keeper part fails, so the state is in the
nearest shaping region, region 1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.bis.region_gaussians import RegionGaussians
from agents.bis.shaping import ShapingModel, ShapingParams
from agents.bis.striker import BisStriker
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.types import Role
from tests.bis.small import small_templates

FAR_OUT = np.array([2.0, 0.0, 0.2, 0.0, -1.2, 0.0])


def model(**kw: object) -> ShapingModel:
    return ShapingModel(small_templates(), ShapingParams(**kw))  # type: ignore[arg-type]


def test_log_pdf_hand_values() -> None:
    m = model(one_sided=False)
    lp = m.gauss.log_pdf(FAR_OUT)
    log_norm_2 = -0.5 * (6 * math.log(0.01) + 6 * math.log(2 * math.pi))
    log_norm_1 = -0.5 * (6 * math.log(0.25) + 6 * math.log(2 * math.pi))
    assert lp[2] == pytest.approx(log_norm_2 - 0.5 * 0.49 / 0.01)
    assert lp[1] == pytest.approx(log_norm_1 - 0.5 * 2.48 / 0.25)
    one = model().gauss.log_pdf(FAR_OUT)
    assert one[2] == pytest.approx(log_norm_2)  # y' counted at the mean
    assert one[1] == pytest.approx(lp[1])  # shaping regions are unchanged


def test_keeper_further_out_is_in_the_target_region() -> None:
    assert model(one_sided=False).locate(FAR_OUT) == (1, False)  # the defect
    assert model().locate(FAR_OUT) == (2, True)


def test_keeper_nearer_the_centre_is_not() -> None:
    z = FAR_OUT.copy()
    z[4] = -0.45
    m = model()
    assert m.current_region(z) == 2
    assert m.keeper_part(z, 2) is False
    assert m.locate(z) == (1, False)
    assert model(keeper_sd=1.0).locate(z) == (2, True)  # 0.45 >= 0.5 - 1 * 0.1


def test_keeper_on_the_other_side_is_not() -> None:
    z = FAR_OUT.copy()
    z[4] = 1.2
    assert model().locate(z)[1] is False


def test_algorithm_1_uses_the_same_test() -> None:
    # From region 1 with the keeper at y' = -0.7: tactic 2 (dt 0.5, response
    # y' -1 per second, half of it applied) predicts y' = -1.2 at striker
    # [2, 0, 0.2]: FAR_OUT, a target state only under the one-sided test.
    z = np.array([1.0, 0.0, 0.0, 0.0, -0.7, 0.0])
    rng = np.random.default_rng(0)
    fixed = model().sample(z, rng)
    old = model(one_sided=False).sample(z, np.random.default_rng(0))
    via_2 = [q for q in fixed if q[-1].tactic == 2]
    assert via_2 and all(q[-1].nxt == 2 for q in via_2)
    assert model().select(fixed).reaches_target  # type: ignore[union-attr]
    assert not any(m.is_target[q[-1].nxt] for q in old for m in [model(one_sided=False)] if q)


def test_kick_rule_uses_the_same_test() -> None:
    agent = BisStriker(templates=small_templates())
    agent.reset(DEFAULT_GEOMETRY, Role.STRIKER, 0)
    assert agent.model is not None
    assert agent._keeper_in_target(FAR_OUT, 2) == agent.model.keeper_part(FAR_OUT, 2) is True


def test_batched_locate_agrees_with_one_state() -> None:
    m = model()
    rng = np.random.default_rng(1)
    states = np.array([2.0, 0.0, 0.2, 0.0, -0.5, 0.0]) + rng.normal(0, 0.3, (200, 6))
    batch = m._locate_many(states)
    assert [int(r) for r in batch] == [m.locate(s)[0] for s in states]


def test_region_gaussians_without_one_sided_regions_are_plain() -> None:
    t = small_templates()
    means = np.array([r.mean for r in t.regions])
    covs = np.array([r.cov for r in t.regions])
    plain = RegionGaussians(means, covs)
    assert np.allclose(plain.log_pdf(FAR_OUT), model(one_sided=False).gauss.log_pdf(FAR_OUT))
