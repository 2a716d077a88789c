"""Schemathesis over every operation of the server's own OpenAPI document, against ``arena serve``.

Every check Schemathesis has (no 5xx, every status, content type, header and
body as the document declares them, 405 with the right ``Allow`` for the methods
a path does not have, ``OPTIONS`` included), in its four phases, a fixed number
of examples and a fixed seed: the same requests on every run. A failure prints
Schemathesis's report, with a ``curl`` line that reproduces each case.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import httpx

from tests.fuzz.serve_process import ServeProcess
from tests.loopback import REPO

HERE = Path(__file__).resolve().parent
CONFIG = HERE / "schemathesis.toml"
SEED = 20261223  # (Schemathesis's deterministic mode draws the same cases without it)
EXAMPLES = 10  # per operation and phase: about 15 s of CI for ~40 operations

# Failures found and not mended yet, each with its defect: the test fails if one of them
# goes away (remove it here then), as it does for any other failure.
# (None now: MatchCreate's numbers took JSON booleans until the REST bodies were made strict.)
KNOWN: dict[tuple[str, str], str] = {}
# The server-log lines of those known failures (the rest of the log must hold no traceback).
KNOWN_LOG: tuple[str, ...] = ()
_HEADING = re.compile(r"^_{3,} ((?:GET|POST|PATCH|PUT|DELETE|OPTIONS|HEAD) \S+) _{3,}$")
_FAILURE = re.compile(r"^- (ST\d+) ")


def schemathesis(
    url: str, examples: int, seed: int, report: Path, timeout_s: float = 600.0
) -> subprocess.CompletedProcess[str]:
    """One Schemathesis run over every operation of ``url``'s document (exit code 0: no failure)."""
    exe = Path(sys.executable).with_name("schemathesis")
    env = {
        **os.environ,
        "PYTHONPATH": str(REPO),
        "SCHEMATHESIS_HOOKS": "tests.fuzz.st_hooks",
        "ARENA_FUZZ_URL": url,
    }
    cmd = [
        str(exe),
        "--no-color",
        "--config-file",
        str(CONFIG),
        "run",
        f"{url}/openapi.json",
        "--checks",
        "all",
        "--max-examples",
        str(examples),
        "--seed",
        str(seed),
        "--generation-deterministic",  # and so no example database
        "--workers",
        "1",
        "--request-timeout",
        "30",
        "--report",
        "junit",
        "--report-junit-path",
        str(report),
    ]
    return subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout_s)


def failures(report: str) -> set[tuple[str, str]]:
    """(operation, failure code) of each failure in Schemathesis's report."""
    out: set[tuple[str, str]] = set()
    operation = None
    for line in report.splitlines():
        if line.startswith("=") and "SUMMARY" in line:
            break
        if (heading := _HEADING.match(line)) is not None:
            operation = heading.group(1)
        elif operation is not None and (failure := _FAILURE.match(line)) is not None:
            out.add((operation, failure.group(1)))
    return out


def test_every_operation_answers_as_its_document_says(server: ServeProcess, tmp_path: Path) -> None:
    document = httpx.get(f"{server.url}/openapi.json", timeout=10).json()
    operations = sum(
        1 for ops in document["paths"].values() for m in ops if m in {"get", "post", "patch"}
    )
    log_start = server.log_size()
    run = schemathesis(server.url, EXAMPLES, SEED, tmp_path / "junit.xml")
    out = run.stdout + run.stderr
    found = failures(out)
    assert found == set(KNOWN), out[-20000:]
    assert run.returncode == (1 if KNOWN else 0), out[-20000:]
    selected = re.search(r"Operations:\s+(\d+) selected / (\d+) total", out)
    assert selected is not None, out[-3000:]
    assert int(selected.group(1)) == int(selected.group(2)) == operations, out[-3000:]
    tested = re.search(r"Tested:\s+(\d+)", out)
    assert tested is not None and int(tested.group(1)) == operations, out[-3000:]
    assert httpx.get(f"{server.url}/api/health", timeout=10).status_code == 200
    unknown = [f for f in server.failures_since(log_start) if not any(k in f for k in KNOWN_LOG)]
    assert unknown == []


def test_options_and_unknown_methods_name_the_documented_methods(server: ServeProcess) -> None:
    """``Allow`` lists exactly the methods the document has for the path (a 405, never a 2xx)."""
    document = httpx.get(f"{server.url}/openapi.json", timeout=10).json()
    client = httpx.Client(base_url=server.url, timeout=10)
    for path, ops in document["paths"].items():
        declared = {m.upper() for m in ops if m in {"get", "post", "patch", "put", "delete"}}
        concrete = re.sub(r"\{[^}]+\}", "x1", path)
        for method in ("OPTIONS", "PUT", "DELETE"):
            if method in declared:
                continue
            r = client.request(method, concrete)
            assert r.status_code == 405, (method, path, r.status_code)
            allow = {m.strip() for m in r.headers["allow"].split(",")}
            assert allow == declared, (method, path, allow, declared)
    client.close()
