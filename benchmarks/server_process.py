"""Start ``arena serve`` in a subprocess on a free port, for the server benchmarks."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import httpx

CHECKOUT = Path(__file__).resolve().parents[1]


class ServerProcess:
    def __init__(self, extra: Sequence[str] = ()) -> None:
        self.tmp = tempfile.TemporaryDirectory(prefix="arena-bench-")
        self.db = Path(self.tmp.name) / "bench.sqlite3"
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "arena_cli.main",
                "serve",
                "--port",
                "0",
                "--db",
                str(self.db),
                "--no-exhibition",
                *extra,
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
        deadline = time.monotonic() + 60  # a loaded machine: seconds to import and bind
        while time.monotonic() < deadline:
            try:
                httpx.get(f"{self.http}/api/health", timeout=1)
                return
            except httpx.TransportError:
                time.sleep(0.025)
        raise RuntimeError("server did not answer in 60 s")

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


# --- a bare sleeper: what this machine's scheduling alone does to a 50 Hz loop ---------

SLEEPER_CODE = """
import asyncio, json, sys, time
sys.path.insert(0, {checkout!r})
from arena_cli.commands.serve import loop_factory
from server.metronome import Metronome

async def main(seconds):
    metronome = Metronome()
    metronome.start()
    late = []
    start = time.monotonic()
    k = 0
    while k * 0.02 < seconds:
        k += 1
        due = start + k * 0.02
        await metronome.sleep_until(due)
        late.append(time.monotonic() - due)
    metronome.stop()
    print(json.dumps(late))

with asyncio.Runner(loop_factory=loop_factory(sys.argv[2])) as r:
    r.run(main(float(sys.argv[1])))
"""


class Sleeper:
    """A process that only runs the server's realtime schedule (50 Hz, same loop and
    metronome, no work).

    Its lateness, measured over the same seconds as the server's, is the part of
    the server's that this machine's scheduling causes whatever the server does.
    """

    def __init__(self, seconds: float, loop: str) -> None:
        code = SLEEPER_CODE.format(checkout=str(CHECKOUT))
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code, str(seconds), loop], stdout=subprocess.PIPE, text=True
        )

    def lateness(self) -> list[float]:
        out, _ = self.proc.communicate(timeout=600)
        late: list[float] = json.loads(out)
        return late


def percentiles_ms(late: Sequence[float]) -> dict[str, float]:
    """p50, p99, p99.9 and max of a lateness sample in milliseconds, as /api/stats gives them."""
    import numpy as np

    a = np.asarray(late) * 1e3
    p50, p99, p999 = np.percentile(a, [50, 99, 99.9])
    return {"p50_ms": p50, "p99_ms": p99, "p999_ms": p999, "max_ms": a.max(), "ticks": a.size}
