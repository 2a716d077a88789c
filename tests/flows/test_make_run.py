"""`make run`, the README's first command, with the ports it documents for a busy machine."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import time
from pathlib import Path

import httpx
import pytest

from tests.loopback import REPO

pytestmark = [pytest.mark.slow]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_make_run_with_other_ports_serves_the_lobby_the_exhibition_and_the_viewer(
    tmp_path: Path,
) -> None:
    readme = (REPO / "README.md").read_text()
    found = re.search(r"`make run (PORT=\d+) (VIEWER_PORT=\d+)`", readme)
    assert found, "the README no longer says how to change make run's ports"
    port, viewer = free_port(), free_port()
    log = tmp_path / "make-run.log"
    env = dict(os.environ)
    with log.open("w") as out:
        proc = subprocess.Popen(
            ["make", "--no-print-directory", "run", f"PORT={port}", f"VIEWER_PORT={viewer}"],
            cwd=REPO,
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,  # Ctrl-C goes to the whole group, as in a terminal
        )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            try:
                if httpx.get(f"{base}/api/exhibition", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        assert httpx.get(base + "/", timeout=5).status_code == 200
        health = httpx.get(f"{base}/api/health", timeout=5).json()
        assert health["status"] == "ok"
        while True:  # the viewer, on the port asked for
            assert time.monotonic() < deadline, log.read_text()
            try:
                if httpx.get(f"http://127.0.0.1:{viewer}", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            raise
    text = log.read_text()
    assert "Traceback" not in text, text
    assert f"http://127.0.0.1:{port}/" in text
