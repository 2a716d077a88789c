"""``arena bench --batch N``: the batched cost beside the scalar one, in one run."""

from __future__ import annotations

import re
import subprocess
import sys


def arena(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "arena_cli", *args], capture_output=True, text=True, check=False
    )


def test_bench_prints_the_batched_lines() -> None:
    r = arena("bench", "--trials", "6", "--repeat", "1", "--batch", "4")
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "full trial:" in out  # the scalar figures are still printed
    assert re.search(r"^batched, 4 slots: +\d+\.\d\d us per tick", out, re.M)
    speed_up = re.search(r"^batched speed-up: (\d+\.\d\d)x", out, re.M)
    ratio = re.search(r"^batched / bare physics: (\d+\.\d)", out, re.M)
    assert speed_up is not None and float(speed_up.group(1)) > 0
    assert ratio is not None and float(ratio.group(1)) > 0


def test_bench_refuses_an_agent_without_a_batched_form() -> None:
    r = arena("bench", "--trials", "2", "--repeat", "1", "--striker", "random", "--batch", "2")
    assert r.returncode != 0
    assert "'random' has no batched form" in r.stderr
