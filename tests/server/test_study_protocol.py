"""The study protocol file: the paper's, bad files (each error names the file and the line),
and the orders worked out by hand for given participant codes."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from arena_core.study_protocol import (
    ProtocolError,
    latin_square,
    load_protocol,
    parse_protocol,
    participant_number,
)
from server.study_sessions import load_study
from tests.loopback import REPO

PAPER = REPO / "studies" / "paper2013.toml"

GOOD = """
[study]
name = "three"
order = "{order}"

[[condition]]
name = "a"
role = "striker"
opponent = "hag"

[[condition.block]]
name = "a1"
trials = 5

[[condition]]
name = "b"
role = "keeper"
opponent = "bis"

[[condition.block]]
name = "b-practice"
practice = true
trials = 2

[[condition.block]]
name = "b1"
trials = 25

[[condition]]
name = "c"
role = "striker"
opponent = "strategic"

[[condition.block]]
name = "c1"
trials = 3
"""


def order_of(order: str, code: str) -> str:
    p = parse_protocol(GOOD.replace("{order}", order), "three.toml")
    return "".join(p.order_for(code)).upper()


def test_the_papers_protocol() -> None:
    p = load_protocol(PAPER)
    assert p.digest == "sha256:" + hashlib.sha256(PAPER.read_bytes()).hexdigest()
    strikers = p.plan_for("P07")
    assert [(b.name, b.condition, b.role, b.opponent, b.trials, b.practice) for b in strikers] == [
        ("hcs-practice", "hcs-vs-hag", "striker", "hag", 2, True),
        ("hcs", "hcs-vs-hag", "striker", "hag", 5, False),
    ]
    keepers = p.plan_for("K01")
    assert [(b.name, b.role, b.opponent, b.trials, b.practice) for b in keepers] == [
        ("bis-practice", "keeper", "bis", 3, True),
        ("bis-run-1", "keeper", "bis", 25, False),
        ("bis-run-2", "keeper", "bis", 25, False),
    ]
    assert all(b.time_limit_s == 60.0 for b in strikers + keepers)  # the paper's one minute
    assert keepers[1].break_s == 120.0 and strikers[1].break_s is None
    assert "consent" in p.consent.lower()
    with pytest.raises(ValueError, match="in no group"):
        p.plan_for("X07")
    assert load_study(PAPER).digest == p.digest  # its agents are registered


def test_a_block_with_repeat_is_several_blocks_named_in_turn() -> None:
    p = parse_protocol(
        GOOD.replace("{order}", "fixed").replace("trials = 25", "trials = 25\nrepeat = 3"), "x"
    )
    assert [b.name for b in p.plan_for("P1")] == ["a1", "b-practice", "b1-1", "b1-2", "b1-3", "c1"]


@pytest.mark.parametrize(
    ("code", "number"), [("P07", 7), ("K12", 12), ("S3-2", 2), ("p007x", 7), ("007", 7)]
)
def test_a_codes_number_is_its_last_digits(code: str, number: int) -> None:
    assert participant_number(code) == number


def test_a_code_without_digits_has_a_stable_number() -> None:
    want = int.from_bytes(hashlib.sha256(b"alice").digest()[:8], "big")
    assert participant_number("alice") == want


@pytest.mark.parametrize(
    ("code", "order"),
    # permutations of ABC in lexicographic order: ABC ACB BAC BCA CAB CBA; k mod 6
    [("P06", "ABC"), ("P07", "ACB"), ("P08", "BAC"), ("P09", "BCA"), ("P10", "CAB"),
     ("P11", "CBA"), ("P12", "ABC")],
)  # fmt: skip
def test_counterbalanced_by_code(code: str, order: str) -> None:
    assert order_of("counterbalanced", code) == order


@pytest.mark.parametrize(
    ("code", "order"),
    # n = 3 (odd): rows ABC BCA CAB, then the same reversed: CBA ACB BAC; k mod 6
    [("P00", "ABC"), ("P01", "BCA"), ("P02", "CAB"), ("P03", "CBA"), ("P04", "ACB"),
     ("P05", "BAC"), ("P06", "ABC")],
)  # fmt: skip
def test_latin_square_by_code(code: str, order: str) -> None:
    assert order_of("latin-square", code) == order


def test_fixed_is_the_files_order_for_everyone() -> None:
    assert {order_of("fixed", c) for c in ("P01", "P02", "P03", "zed")} == {"ABC"}


def test_latin_square_of_four_is_balanced() -> None:
    rows = latin_square(4)
    assert ["".join("ABCD"[i] for i in r) for r in rows] == ["ABDC", "BCAD", "CDBA", "DACB"]
    firsts = [r[0] for r in rows]
    pairs = {(r[i], r[i + 1]) for r in rows for i in range(3)}
    assert sorted(firsts) == [0, 1, 2, 3] and len(pairs) == 12  # each ordered pair once
    assert order_of("latin-square", "P05") == "BAC"  # three conditions: row 5 of 6


MINIMAL = """[study]
name = "m"

[[condition]]
name = "c"
role = "striker"
opponent = "hag"

[[condition.block]]
name = "b"
trials = 5
"""


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        (MINIMAL.replace('name = "m"', 'name = "m'), 2, "Illegal character"),  # TOML syntax
        (MINIMAL.replace("trials = 5", "trails = 5"), 11, "unknown key 'trails'"),
        (MINIMAL.replace("trials = 5", "trials = 0"), 11, "trials must be in [1, 1000]"),
        (MINIMAL.replace("trials = 5", 'trials = "five"'), 11, "trials must be a whole number"),
        (MINIMAL.replace('role = "striker"', 'role = "goalie"'), 6, "striker or keeper"),
        (MINIMAL.replace('name = "b"', 'name = "B b"'), 10, "name 'B b'"),
        (MINIMAL.replace('opponent = "hag"\n', ""), 4, "needs 'opponent'"),
        (MINIMAL.replace('[study]\nname = "m"\n', ""), None, "needs a [study] table"),
        (MINIMAL.replace('name = "m"', 'name = "m"\norder = "random"'), 3, "order must be one of"),
        (MINIMAL + '\n[[condition.block]]\nname = "b"\ntrials = 1\n', 14, "two blocks are named"),
        (MINIMAL + '\n[[group]]\nname = "g"\ncodes = "P[0-9"\nconditions = ["c"]\n', 15, "regular"),
        (MINIMAL + '\n[[group]]\nname = "g"\ncodes = "P"\nconditions = ["d"]\n', 16, "no cond"),
        (MINIMAL.replace("trials = 5", "trials = 5\nbreak_s = -1"), 12, "break_s must be in"),
        (MINIMAL.replace("trials = 5", "trials = 5\npractice = 1"), 12, "true or false"),
        (MINIMAL.replace('name = "c"', 'name = "c"\ntime_limit_s = 1e9'), 6, "time_limit_s"),
    ],
)  # fmt: skip
def test_a_bad_file_is_refused_naming_the_file_and_the_line(
    text: str, line: int | None, words: str
) -> None:
    with pytest.raises(ProtocolError) as got:
        parse_protocol(text, "studies/bad.toml")
    message = str(got.value)
    assert got.value.line == line, message
    where = "studies/bad.toml" + ("" if line is None else f", line {line}")
    assert message.startswith(where + ": "), message
    assert words in message


def test_an_unknown_opponent_is_refused_by_the_server_naming_its_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(MINIMAL.replace('opponent = "hag"', 'opponent = "hagg"'))
    with pytest.raises(ProtocolError, match=r"bad\.toml, line 7: .*unknown agent 'hagg'"):
        load_study(bad)


def test_a_missing_or_binary_file_says_so(tmp_path: Path) -> None:
    with pytest.raises(ProtocolError, match="cannot read the protocol"):
        load_protocol(tmp_path / "none.toml")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe[study]")
    with pytest.raises(ProtocolError, match="not UTF-8"):
        load_protocol(tmp_path / "bin.toml")


def test_a_code_that_the_study_does_not_take_is_refused() -> None:
    p = parse_protocol(
        MINIMAL.replace('name = "m"', 'name = "m"\nparticipant_codes = "P[0-9]{2}"'), "x"
    )
    assert len(p.plan_for("P01")) == 1
    with pytest.raises(ValueError, match="does not match"):
        p.plan_for("P1")


def test_arena_serve_refuses_a_bad_protocol_naming_its_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from arena_cli.main import main

    bad = tmp_path / "bad.toml"
    bad.write_text(MINIMAL.replace("trials = 5", "trials = 0"))
    with pytest.raises(SystemExit) as e:
        main(["serve", "--study", str(bad), "--port", "0", "--db", str(tmp_path / "x.db")])
    assert e.value.code == 2
    err = capsys.readouterr().err
    why = "block 'b': trials must be in [1, 1000], got 0"
    assert err == f"arena: error: --study: {bad}, line 11: {why}\n"
    assert not (tmp_path / "x.db").exists()  # refused before anything started


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["teleop", "--study"], "--study needs --participant CODE"),
        (["teleop", "--study", "--participant", "P 7"], "--study needs --participant CODE"),
        (["teleop", "--study", "--participant", "P7", "--role", "striker"], "no --role or --token"),
    ],
)
def test_arena_teleop_study_arguments(
    argv: list[str], words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from arena_cli.main import main

    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2 and words in capsys.readouterr().err


def test_arena_serve_refuses_templates_it_was_not_given(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from arena_cli.main import main

    bad = tmp_path / "bad.toml"
    bad.write_text(
        MINIMAL.replace('opponent = "hag"', 'opponent = "bis"\ntemplates = "mine.json.gz"')
    )
    with pytest.raises(SystemExit):
        main(["serve", "--study", str(bad), "--port", "0", "--db", str(tmp_path / "x.db")])
    err = capsys.readouterr().err
    assert f"{bad}, line 8: condition 'c': no templates 'mine.json.gz' on this server" in err
