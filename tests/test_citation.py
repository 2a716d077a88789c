"""CITATION.cff: the fields CFF 1.2.0 requires, and the paper cited as the paper names itself."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO.parent / "shared" / "paper" / "bayesian-interaction-shaping-aamas2013.txt"


def test_citation_file_has_cff_required_fields_and_the_paper() -> None:
    cff = yaml.safe_load((REPO / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0"
    for key in ("message", "title", "authors"):  # required by the CFF 1.2.0 schema
        assert cff[key], key
    paper = cff["preferred-citation"]
    assert paper["type"] == "conference-paper" and paper["year"] == 2013
    assert [a["family-names"] for a in paper["authors"]] == ["Valtazanos", "Ramamoorthy"]
    assert (paper["start"], paper["end"]) == (63, 70)
    assert "Bayesian interaction shaping" in paper["title"]


def test_citation_title_is_the_papers_own() -> None:
    if not PAPER.exists():
        pytest.skip("the paper's text is beside the checkout on the team's machines only")
    first = PAPER.read_text().split("\n")[2]  # "Valtazanos, A & ..., <title>. in ..."
    cff = yaml.safe_load((REPO / "CITATION.cff").read_text())
    assert cff["preferred-citation"]["title"] in first
