"""The viewer's words for outcomes (web/status_panel.py), as the pages say them (words.js)."""

from __future__ import annotations

from web.status_panel import outcome_words


def test_a_conceded_trial_says_who_gave_it_up() -> None:
    assert outcome_words({"outcome": "conceded", "reason": "the keeper conceded"}) == (
        "given up by the keeper"
    )
    assert outcome_words({"outcome": "conceded", "reason": ""}) == "given up"
    assert outcome_words({"outcome": "timeout", "reason": "no kick in time"}) == "time up"
