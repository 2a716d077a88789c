"""``arena teleop`` arguments: bad ones end with one line and status 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from arena_cli.main import main
from teleop.config import DEFAULT_CONFIG, DEFAULT_TOML, load_config
from teleop.pad_client import MatchAddress, parse_match_url


def test_print_config_prints_the_default_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main(["teleop", "--role", "striker", "--print-config"]) == 0
    out = capsys.readouterr().out
    assert out == DEFAULT_TOML
    p = tmp_path / "pad.toml"
    p.write_text(out, encoding="utf-8")
    assert load_config(p) == DEFAULT_CONFIG


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["teleop"], "the following arguments are required: --role"),
        (["teleop", "--role", "goalie"], "invalid choice: 'goalie'"),
        (["teleop", "--role", "keeper", "--pad", "-1"], "must be >= 0"),
        (["teleop", "--role", "keeper", "--url", "ftp://x/ws/matches/m_1"], "not a server URL"),
        (["teleop", "--role", "keeper", "--url", "http://h:1/matches/"], "no match id"),
        (["teleop", "--role", "keeper", "--url", "http://h:1/lobby"], "names no match"),
        (["teleop", "--role", "keeper", "--config", "/nonexistent.toml"], "cannot read"),
    ],
)
def test_bad_arguments(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("arena: error: ") and message in err
    assert err.count("\n") == 1


def test_bad_config_file_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("[axes]\ndx = 'sideways'\n", encoding="utf-8")
    with pytest.raises(SystemExit):
        main(["teleop", "--role", "striker", "--config", str(p)])
    assert f"arena: error: {p}: axes.dx: unknown axis 'sideways'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        (
            "ws://127.0.0.1:8000/ws/matches/m_1",
            ("http://127.0.0.1:8000", "ws://127.0.0.1:8000", "m_1"),
        ),
        (
            "wss://arena.example/ws/matches/m_2",
            ("https://arena.example", "wss://arena.example", "m_2"),
        ),
        (
            "http://localhost:8000/matches/m_3",
            ("http://localhost:8000", "ws://localhost:8000", "m_3"),
        ),
        (
            "http://localhost:8000/api/matches/m_4/",
            ("http://localhost:8000", "ws://localhost:8000", "m_4"),
        ),
        ("http://localhost:8000", ("http://localhost:8000", "ws://localhost:8000", None)),
        ("http://localhost:8000/", ("http://localhost:8000", "ws://localhost:8000", None)),
    ],
)
def test_match_urls(url: str, expected: tuple[str, str, str | None]) -> None:
    a = parse_match_url(url)
    assert a == MatchAddress(*expected)
    if a.match_id:
        assert a.ws_url(a.match_id) == f"{expected[1]}/ws/matches/{expected[2]}"
