"""Learning against an adaptive keeper (issue 21): save-dive, forget and sample, by hand."""

from __future__ import annotations

import numpy as np
import pytest

from agents.bis.shaping import Choice, ShapingModel, ShapingParams, Step
from agents.bis.striker import BisStriker
from agents.bis.variants import variant_settings
from arena_core.geometry import FieldGeometry
from arena_core.types import Role
from tests.bis.small import small_templates

# The small templates' mean lateral responses: tactic 1 -0.25, tactic 2 -1 (m per s),
# so mobility's prior is 3 * mean(0.25^2, 1^2) = 3 * 0.53125 = 1.59375 on both sums.
PRIOR = 1.59375


def test_names_map_to_settings() -> None:
    assert variant_settings("save-dive")[0].save_is_dive is True
    assert variant_settings("forget")[0].forget == 0.7
    assert variant_settings("sample")[1].selection == "sample"
    assert variant_settings("reset")[0].reset_trial is True
    s, e, _ = variant_settings(None)
    assert s.save_is_dive is False and s.forget == 1.0 and e.selection == "bayes"


@pytest.mark.parametrize("f", [0.0, -0.1, 1.5])
def test_forget_out_of_range_is_refused(f: float) -> None:
    with pytest.raises(ValueError, match="forget must be in"):
        ShapingParams(forget=f)


def test_a_save_counts_as_a_dive_only_with_save_is_dive() -> None:
    plain = ShapingModel(small_templates(), ShapingParams())
    plain.update_dive(False, saved=True)  # prior 2 dives of 2, then a shot not dived at
    assert plain.dive_belief == pytest.approx(2 / 3)
    m = ShapingModel(small_templates(), ShapingParams(save_is_dive=True))
    m.update_dive(False, saved=True)  # 3 of 3
    assert m.dive_belief == pytest.approx(1.0)
    m.update_dive(False, saved=False)  # a goal or a miss within reach, no dive: 3 of 4
    assert m.dive_belief == pytest.approx(0.75)


def test_forget_decays_the_data_not_the_priors() -> None:
    m = ShapingModel(small_templates(), ShapingParams(forget=0.5))
    assert m._follow_xy == pytest.approx(PRIOR)
    # Tactic 2 over 1 s: expected lateral e = -1, observed 0 (a keeper that does not follow).
    m._learn_mobility(2, 0.0, 1.0)
    assert m.mobility == pytest.approx(PRIOR / (PRIOR + 1.0))  # 0.6145
    m.update_dive(False)  # 2 of 3
    m.update_reaction(0.0)  # (2 + 0) / 3
    assert (m.dive_belief, m.reaction) == (pytest.approx(2 / 3), pytest.approx(2 / 3))
    m.forget_trial()
    # xx = prior + 0.5 * 1, xy = prior + 0.5 * 0; dives 2 of 2 + 0.5; reaction 2 / 2.5.
    assert m.mobility == pytest.approx(PRIOR / (PRIOR + 0.5))  # 0.7612
    assert m.dive_belief == pytest.approx(0.8)
    assert m.reaction == pytest.approx(0.8)
    for _ in range(40):  # forgotten: back to the templates' keeper
        m.forget_trial()
    assert (m.mobility, m.dive_belief, m.reaction) == pytest.approx((1.0, 1.0, 1.0))


def _beliefs(m: ShapingModel) -> tuple[float, ...]:
    sums = (m._follow_xy, m._follow_xx, m._dives, m._dive_trials, m._reaction_sum)
    return (*sums, m.mobility, m.reach_prob(1, 1, 2, 2))


def test_no_forgetting_and_no_learning_change_nothing() -> None:
    # (LEARNING_ONLY: with no-update, save-dive, forget and reset change nothing.)
    off = ShapingParams(forget=0.5, learn=False, save_is_dive=True, reset_trial=True)
    for params in (ShapingParams(), off):
        m = ShapingModel(small_templates(), params)
        m._learn_mobility(2, 0.0, 1.0)
        m.update_dive(False, saved=True)
        m.update_reachability(1, 2, 2, 1)
        before = _beliefs(m)
        m.forget_trial()
        assert _beliefs(m) == before
        assert len(m.rd) == (0 if params is off else 1)


class _Draws:
    def __init__(self, *u: float) -> None:
        self.u = list(u)

    def random(self) -> float:
        return self.u.pop(0)


def _striker() -> BisStriker:
    s, e, _ = variant_settings("sample")
    a = BisStriker(s, e, small_templates())
    a.reset(FieldGeometry(), Role.STRIKER, 0)
    return a


def test_sample_draws_a_sequence_with_its_posterior_probability() -> None:
    a = _striker()
    # Two sequences from region 1: tactic 2 reaches the target region 2, tactic 3 does not.
    seqs: list[tuple[Step, ...]] = [(Step(3, 1, 0),), (), (Step(2, 1, 2),)]
    choice = Choice(seqs[2], 0.8, True, False, (0.2, 0.8))
    # cdf (0.2, 1.0): a draw below 0.2 picks the first candidate, from 0.2 on the second.
    a.rng = _Draws(0.1, 0.2, 0.999)  # type: ignore[assignment]
    first = a._sampled(seqs, choice)
    assert first.sequence == seqs[0] and first.posterior == 0.2
    assert first.reaches_target is False and first.fallback is False
    assert a._sampled(seqs, choice).sequence == seqs[2]
    assert a._sampled(seqs, choice).reaches_target is True


def test_sample_leaves_the_fallback_alone() -> None:
    a = _striker()
    seqs: list[tuple[Step, ...]] = [(Step(3, 1, 0),), (Step(0, 0, 1),)]
    fallback = Choice(seqs[0], 0.5, False, True, (0.5, 0.5))
    a.rng = _Draws()  # type: ignore[assignment]  # no draw may be taken
    assert a._sampled(seqs, fallback) is fallback


def test_reset_restores_eqs_13_and_14_after_a_trial() -> None:
    m = ShapingModel(small_templates(), ShapingParams(reset_trial=True, merge_short=False))
    template = m.responses[2].cache.copy()  # [[0, -1, 0]], m = 1
    cdf = m._tactic_cdf.copy()
    # Eq. 13: the keeper stood still during tactic 2 (0.5 s): the response becomes 0.
    m.update_responses(2, [np.zeros(3), np.zeros(3)], [0.0, 0.5])
    assert m.responses[2].cache[-1][1] == 0.0
    # Eq. 14: tactic 2 from region 1 ended in region 1, not the target region 2.
    m.update_reachability(1, 2, 2, 1)
    assert m.reach_prob(2, 1, 2, 2) < 1.0
    m.update_dive(False)
    m.forget_trial()
    assert np.array_equal(m.responses[2].cache, template)
    assert m._resp_pad[2, 0, 1] == -1.0 and m._resp_count[2] == 1
    assert m.reach_prob(2, 1, 2, 2) == 1.0 and m.rd == {}
    assert np.array_equal(m._tactic_cdf, cdf)
    assert m.dive_belief == pytest.approx(2 / 3)  # the issue-21 beliefs are kept
