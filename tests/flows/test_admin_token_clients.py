"""The Python clients against a server that asks for its admin token (`--admin-token`, `--lan`):
without the token they say what to do; with ``ARENA_ADMIN_TOKEN`` set they work."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import httpx

from tests.flows.conftest import ServeFactory
from tests.flows.readme import local_argv
from tests.loopback import REPO

TOKEN = "lab-operator-7"


def arena(*args: str, token: str | None) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "ARENA_ADMIN_TOKEN"}
    if token:
        env["ARENA_ADMIN_TOKEN"] = token
    return subprocess.run(
        local_argv(["arena", *args]), cwd=REPO, env=env, capture_output=True, text=True, timeout=120
    )


def test_agent_and_learn_use_arena_admin_token(arena_serve: ServeFactory, tmp_path: Path) -> None:
    served = arena_serve("--admin-token", TOKEN)
    admin = {"Authorization": f"Bearer {TOKEN}"}
    r = httpx.post(
        served.url + "/api/matches",
        json={"trials": 2, "clock": "lockstep", "seed": 1,
              "striker": {"kind": "remote_agent", "agent": "feint"},
              "keeper": {"kind": "agent", "agent": "hag"}},
        headers=admin, timeout=10,
    )  # fmt: skip
    assert r.status_code == 201, r.text
    url = f"{served.url}/api/matches/{r.json()['id']}"
    refused = arena("agent", "--agent", "feint", "--role", "striker", "--url", url, token=None)
    assert refused.returncode != 0 and "ARENA_ADMIN_TOKEN" in refused.stderr
    played = arena("agent", "--agent", "feint", "--role", "striker", "--url", url, token=TOKEN)
    assert played.returncode == 0, played.stderr
    assert len(served.get(url.replace(served.url, "") + "/trials")) == 2
    out = str(tmp_path / "t.json.gz")
    refused = arena("learn", "--demos", served.url, "--all", "--out", out, token=None)
    assert refused.returncode == 2 and "ARENA_ADMIN_TOKEN" in refused.stderr
    learned = arena("learn", "--demos", served.url, "--all", "--out", out, token=TOKEN)
    assert learned.returncode == 0, learned.stderr
    assert "read 2 trials" in learned.stdout + learned.stderr
