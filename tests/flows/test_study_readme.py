"""README examples 14 to 16 as written, against `arena serve` as a process: the paper's
protocol served, a participant's plan read, the sessions listed."""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path

import httpx
import pytest

from tests.flows.conftest import ServeFactory
from tests.flows.readme import readme_argv
from tests.loopback import REPO

pytestmark = pytest.mark.slow


def curl(argv: list[str]) -> object:
    out = subprocess.run(argv, capture_output=True, text=True, timeout=30, check=True).stdout
    return json.loads(out)


def test_examples_14_to_16_serve_the_papers_protocol_and_read_it(
    arena_serve: ServeFactory, tmp_path: Path
) -> None:
    db = tmp_path / "study.sqlite3"
    argv = readme_argv(14, subs={"data/study.sqlite3": str(db)})
    assert argv[3] == "serve"
    served = arena_serve(*argv[4:], db=db)
    protocol = served.get("/api/study/protocol")
    paper = REPO / "studies" / "paper2013.toml"
    assert protocol["digest"] == "sha256:" + hashlib.sha256(paper.read_bytes()).hexdigest()
    subs = {"http://127.0.0.1:8000": served.url}
    plan = curl(readme_argv(15, subs=subs))
    assert isinstance(plan, dict) and plan["participant"] == "P07"
    assert [(b["name"], b["trials"], b["practice"]) for b in plan["blocks"]] == [
        ("hcs-practice", 2, True),
        ("hcs", 5, False),
    ]
    # A participant opens a session (the study page does this with the code typed in).
    r = httpx.post(f"{served.url}/api/study/sessions", json={"participant": "K01"}, timeout=10)
    assert r.status_code == 200, r.text
    sessions = curl(readme_argv(16, subs=subs))
    assert isinstance(sessions, list)
    (k01,) = sessions
    assert k01["participant"] == "K01" and k01["state"] == "active"
    assert k01["position"] == {"block": 0, "trial": 0} and k01["match"] is None
    assert [b["name"] for b in k01["blocks"]] == ["bis-practice", "bis-run-1", "bis-run-2"]
    assert db.exists()
