from __future__ import annotations

import json
import subprocess
import sys

import pytest


def arena(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "arena_cli.main", *args], capture_output=True, text=True, timeout=120
    )


def test_play_json_is_complete_and_identical_across_runs() -> None:
    args = (
        "play",
        "--striker",
        "feint",
        "--keeper",
        "hag",
        "--trials",
        "3",
        "--seed",
        "7",
        "--json",
        "-",
    )
    first, second = arena(*args), arena(*args)
    assert first.returncode == 0, first.stderr
    assert first.stdout == second.stdout
    data = json.loads(first.stdout)
    assert (data["striker"], data["keeper"], data["seed"]) == ("feint", "hag", 7)
    assert [t["index"] for t in data["trials"]] == [0, 1, 2]
    assert set(data["trials"][0]) == {
        "index",
        "seed",
        "outcome",
        "duration_s",
        "kick_time_s",
        "final_d_star_m",
    }
    assert data["goals"] == sum(t["outcome"] == "goal" for t in data["trials"])
    assert data["success_rate"] == pytest.approx(data["goals"] / 3)
    # The per-trial lines go to stderr when the JSON takes stdout.
    assert first.stderr.count("trial ") == 3


def test_play_writes_json_to_a_file(tmp_path: object) -> None:
    import pathlib

    out = pathlib.Path(str(tmp_path)) / "r.json"
    res = arena("play", "--trials", "1", "--json", str(out))
    assert res.returncode == 0
    assert json.loads(out.read_text())["trials"][0]["index"] == 0
    assert "trial   0" in res.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("play", "--striker", "nobody"), "unknown agent 'nobody'"),
        (("play", "--striker", "hag"), "cannot play striker"),
        (("play", "--keeper", "corner"), "cannot play keeper"),
        (("play", "--trials", "0"), "must be >= 1"),
        (("play", "--trials", "lots"), "not a whole number"),
        (("play", "--seed", "-3"), "must be >= 0"),
        (("play", "--json", "/nonexistent/dir/x.json", "--trials", "1"), "cannot write"),
        (("fly",), "invalid choice"),
    ],
)
def test_bad_arguments_give_one_line_and_status_2(args: tuple[str, ...], message: str) -> None:
    res = arena(*args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("arena: error: ")
    assert message in lines[0]


def test_play_gives_the_strategic_keeper_the_exact_sensing_it_asks_for() -> None:
    from agents.registry import make_agent
    from arena_core.rollout import play_set
    from arena_core.tick import needs_of, trial_config
    from arena_core.types import Role, TrialConfig

    res = arena(
        "play", "--striker", "feint", "--keeper", "strategic", "--trials", "2", "--json", "-"
    )
    assert res.returncode == 0, res.stderr
    got = [
        (t["outcome"], t["duration_s"], t["kick_time_s"]) for t in json.loads(res.stdout)["trials"]
    ]

    def locally(config_of: str) -> list[tuple[str, float, float | None]]:
        striker, keeper = make_agent("feint", Role.STRIKER), make_agent("strategic", Role.KEEPER)
        config = (
            trial_config(needs_of(striker), needs_of(keeper))
            if config_of == "needs"
            else TrialConfig()
        )
        assert (config_of == "needs") == config.keeper_sensing.full_visibility
        results = play_set(striker, keeper, 2, 0, config)
        return [(r.outcome.value, r.duration_s, r.kick_time_s) for r in results]

    assert got == locally("needs")
    assert got != locally("default"), "the keeper's delayed, noisy sensing gives other trials"
