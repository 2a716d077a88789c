"""Every numbered README example is run by a test that reads it from README.md.

A test "runs" example N when it calls ``readme_example(N)``, ``readme_argv(N, ...)``,
``readme_text(N)`` or ``readme_emphasis(N)`` (tests/flows/readme.py) and does what
the example says with what it read. This test finds those calls in the test
sources, so a new example without a test, or a test of an example that is gone,
fails here.
"""

from __future__ import annotations

import re
from pathlib import Path

from tests.flows.readme import EXAMPLES, README, examples, examples_of, readme_argv, readme_emphasis

TESTS = Path(__file__).resolve().parents[1]
_CALL = re.compile(r"readme_(?:example|argv|text|emphasis)\(\s*(\d+)")


def _referenced() -> dict[int, set[str]]:
    found: dict[int, set[str]] = {}
    for path in TESTS.rglob("*.py"):
        if path.name in ("readme.py", "test_readme.py"):
            continue
        for m in _CALL.finditer(path.read_text()):
            found.setdefault(int(m.group(1)), set()).add(str(path.relative_to(TESTS)))
    return found


def test_every_numbered_example_is_run_by_a_test() -> None:
    numbers = set(examples())
    referenced = _referenced()
    missing = sorted(numbers - set(referenced))
    assert not missing, f"README examples no test runs: {missing}"


def test_examples_are_numbered_one_to_n_without_a_gap_in_the_pages_order() -> None:
    numbers = list(examples_of(EXAMPLES))  # in the order the page gives them
    assert numbers == list(range(1, len(numbers) + 1)), numbers


def test_no_test_runs_an_example_the_readme_does_not_have() -> None:
    stale = {n: files for n, files in _referenced().items() if n not in examples()}
    assert not stale, f"tests run README examples that are gone: {stale}"


def test_the_parser_reads_a_code_block_with_an_open_quote_as_one_command() -> None:
    # example 31 is a curl whose JSON body spans three lines of the README
    argv = readme_argv(31)
    assert argv[:4] == ["curl", "-s", "-X", "POST"]
    assert argv[-2] == "-d" and argv[-1].startswith("{") and argv[-1].endswith("}")
    assert EXAMPLES.read_text().count("m_XXXX") >= 1
    assert readme_emphasis(1) == ["Play striker"]


def test_the_readme_shows_a_few_examples_each_one_of_docs_examples() -> None:
    # The README is short: one example a flow; docs/examples.md has them all (examples()
    # refuses a README example that differs from the docs' one of the same number).
    shown, full = set(examples_of(README)), set(examples_of(EXAMPLES))
    assert shown <= full, sorted(shown - full)
    assert 8 <= len(shown) <= 20 and len(full) > 2 * len(shown), (len(shown), len(full))


def test_the_readme_is_short_and_its_table_cells_are_too() -> None:
    lines = README.read_text().splitlines()
    assert len(lines) <= 200, len(lines)
    cells = [c.strip() for x in lines if x.startswith("|") for c in x.strip("|").split("|")]
    assert cells and max(len(c) for c in cells) <= 300, max(cells, key=len)
