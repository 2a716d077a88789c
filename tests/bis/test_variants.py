"""Issue 13: every BIS variant is a named parameter setting; each switch on a hand case."""

from __future__ import annotations

import numpy as np
import pytest

from agents.bis.shaping import ShapingModel, ShapingParams
from agents.bis.striker import BisStriker
from agents.bis.variants import relearned, variant_settings
from agents.registry import make_agent
from arena_core.types import Role
from tests.bis.small import small_templates


def test_names_map_to_settings() -> None:
    s, e, d = variant_settings(None)
    assert (s, e, d) == (ShapingParams(), variant_settings(None)[1], None)
    assert variant_settings("no-update")[0].learn is False
    assert variant_settings("mean")[1].execution == "mean"
    assert variant_settings("random")[1].selection == "random"
    assert variant_settings("two-sided")[0].one_sided is False
    assert variant_settings("m8")[0].min_bound == 8
    assert variant_settings("exec-dt")[0].eq6_duration == "executed"
    assert variant_settings("u3")[0].u == 3
    assert variant_settings("full-dt")[1].end_early is False
    assert variant_settings("fine")[2] == 1.0
    s, e, _ = variant_settings("mean+no-update")
    assert s.learn is False and e.execution == "mean"


def test_unknown_variant_is_one_line() -> None:
    with pytest.raises(ValueError, match="unknown bis variant 'nope'; known: no-update"):
        variant_settings("m8+nope")
    with pytest.raises(ValueError, match="unknown bis variant"):
        make_agent("bis:nope", Role.STRIKER)


def test_m8_keeps_eight_responses() -> None:
    # Tactic 2 has m = 1: each measurement replaces the template's response.
    for bound, held in ((0, 1), (8, 4)):
        m = ShapingModel(small_templates(), ShapingParams(min_bound=bound, merge_short=False))
        for _ in range(3):
            m.update_responses(2, [np.zeros(3), np.array([0.0, -0.5, 0.0])], [0.0, 0.5])
        assert len(m.responses[2].items) == held
        # The newest is the measured -0.5 m over 0.5 s: -1 per n_bar.
        assert m.responses[2].cache[-1][1] == pytest.approx(-1.0)


def test_exec_dt_predicts_over_the_executed_duration() -> None:
    # Tactic 2: dt 0.5, response y' -1 per s. Run once for 0.25 s: the mean of
    # 0.5 (the template's, counted as one run) and 0.25 is 0.375 s, so eq. 6
    # moves the keeper by -0.375 instead of -0.5.
    m = ShapingModel(small_templates(), ShapingParams(eq6_duration="executed"))
    plain = ShapingModel(small_templates(), ShapingParams())
    m.update_duration(2, 0.25)
    plain.update_duration(2, 0.25)  # "template": no change
    assert m.exec_dt[2] == pytest.approx(0.375)
    assert m._seg_weight[2][0] == pytest.approx(0.375)
    assert plain._seg_weight[2][0] == pytest.approx(0.5)
    off = ShapingModel(small_templates(), ShapingParams(eq6_duration="executed", learn=False))
    off.update_duration(2, 0.25)
    assert off.exec_dt[2] == pytest.approx(0.5)  # no-update learns no durations either


def test_fine_relearns_at_the_papers_granularity() -> None:
    t = relearned(1.0)
    assert len(t.regions) == 133  # the paper: 134
    agent = make_agent("bis:fine", Role.STRIKER)
    assert isinstance(agent, BisStriker) and agent._templates is t


def test_u3_plans_three_tactics_between_selections() -> None:
    a = make_agent("bis:u3", Role.STRIKER)
    assert isinstance(a, BisStriker) and a.params.u == 3
