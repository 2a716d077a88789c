"""``arena serve --limit NAME=VALUE``: a limit of docs/server.md set from the shell."""

from __future__ import annotations

import subprocess
import sys

import httpx
import pytest

from arena_cli.commands.limit_option import numeric_fields
from tests.flows.conftest import ServeFactory
from tests.loopback import REPO

WAITING = {"clock": "lockstep", "striker": {"kind": "remote_agent", "agent": "feint"}}


def test_a_limit_set_on_the_command_line_is_the_one_the_server_keeps(
    arena_serve: ServeFactory,
) -> None:
    served = arena_serve("--limit", "max_waiting_matches=1")
    first = httpx.post(served.url + "/api/matches", json=WAITING, timeout=10)
    assert first.status_code == 201, first.text
    second = httpx.post(served.url + "/api/matches", json=WAITING, timeout=10)
    assert second.status_code == 429, second.text  # the default would have taken 64


def test_the_limits_docs_name_are_the_ones_the_option_knows() -> None:
    doc = (REPO / "docs" / "server.md").read_text()
    for name in ("max_waiting_matches", "max_errors", "websockets_per_s", "body_timeout_s"):
        assert name in numeric_fields() and f"`{name}`" in doc


@pytest.mark.parametrize(
    ("item", "says"),
    [
        ("max_waiting=3", "no limit named 'max_waiting'"),
        ("max_waiting_matches", "wants NAME=VALUE"),
        ("max_waiting_matches=2.5", "a whole number"),
        ("max_errors=-1", "must be finite and >= 0"),
        ("body_timeout_s=nan", "must be finite and >= 0"),
        ("grace_s=3", "no limit named 'grace_s'"),  # it has --grace
    ],
)
def test_a_bad_limit_is_a_one_line_error_before_anything_starts(item: str, says: str) -> None:
    res = subprocess.run(
        [sys.executable, "-m", "arena_cli", "serve", "--port", "0", "--limit", item],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2, res.stdout + res.stderr
    assert says in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
