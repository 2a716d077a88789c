"""Start ``arena serve`` in a subprocess on a free port, for the server benchmarks."""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

CHECKOUT = Path(__file__).resolve().parents[1]


class ServerProcess:
    def __init__(self) -> None:
        self.tmp = tempfile.TemporaryDirectory(prefix="arena-bench-")
        self.db = Path(self.tmp.name) / "bench.sqlite3"
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "server.cli",
                "serve",
                "--port",
                "0",
                "--db",
                str(self.db),
                "--no-exhibition",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=CHECKOUT,
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        found = re.search(r":(\d+)/", line)
        if found is None:
            raise RuntimeError(f"server did not start: {line}")
        self.port = int(found.group(1))
        self.http = f"http://127.0.0.1:{self.port}"
        for _ in range(400):
            try:
                httpx.get(f"{self.http}/api/health", timeout=1)
                return
            except httpx.TransportError:
                time.sleep(0.025)
        raise RuntimeError("server did not answer")

    def ws(self, match_id: str) -> str:
        return f"ws://127.0.0.1:{self.port}/ws/matches/{match_id}"

    def create(self, **body: object) -> dict[str, object]:
        r = httpx.post(f"{self.http}/api/matches", json=body, timeout=10)
        r.raise_for_status()
        out: dict[str, object] = r.json()
        return out

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self.tmp.cleanup()
