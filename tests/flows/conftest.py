"""``arena serve`` as a process, as a user starts it, for the flow tests.

Every flow test starts the real command, drives it the way a person or a
program would, and at the end stops it with SIGINT (Ctrl-C) and checks that
its log holds no traceback: a flow that "worked" while the server logged a
crash did not work.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import signal
import subprocess
import time
from collections.abc import Callable, Coroutine, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import httpx
import pytest

from tests.loopback import start_serve_process
from tests.waiting import wait_for


@dataclass
class Served:
    proc: subprocess.Popen[bytes]
    url: str
    db: Path
    log: Path
    stopped: bool = field(default=False)

    @property
    def ws(self) -> str:
        return "ws" + self.url[len("http") :]

    def get(self, path: str, **kw: Any) -> Any:
        r = httpx.get(self.url + path, timeout=10, **kw)
        assert r.status_code == 200, f"GET {path}: {r.status_code} {r.text}"
        return r.json()

    def create(self, **body: Any) -> dict[str, Any]:
        r = httpx.post(self.url + "/api/matches", json=body, timeout=10)
        assert r.status_code == 201, r.text
        out: dict[str, Any] = r.json()
        return out

    def end(self, match_id: str) -> None:
        httpx.post(f"{self.url}/api/matches/{match_id}/end", timeout=10)

    def wait_trials(self, match_id: str, n: int, timeout_s: float = 90.0) -> list[dict[str, Any]]:
        """The match's first ``n`` recorded trials, once the server has committed them."""
        deadline = time.monotonic() + timeout_s
        while True:
            trials: list[dict[str, Any]] = self.get(f"/api/matches/{match_id}/trials")
            if len(trials) >= n:
                return trials
            assert self.proc.poll() is None, f"arena serve exited: {self.log_text()}"
            assert time.monotonic() < deadline, f"{len(trials)} of {n} trials in {timeout_s} s"
            time.sleep(0.2)

    def alive(self) -> None:
        assert self.proc.poll() is None, f"arena serve exited: {self.log_text()}"

    def wait_for(self, pred: Callable[[], Any], timeout_s: float = 30.0, what: str = "") -> Any:
        return wait_for(pred, timeout_s, what, interval_s=0.1, alive=self.alive)

    def wait_trial_time(self, match_id: str, t_s: float, timeout_s: float = 60.0) -> float:
        """Watch the match as a spectator until its live trial's clock reaches ``t_s``."""
        from websockets.sync.client import connect

        deadline = time.monotonic() + timeout_s
        with connect(f"{self.ws}/ws/matches/{match_id}", open_timeout=10) as ws:
            ws.send(json.dumps({"type": "join", "role": "spectator"}))
            while True:
                left = deadline - time.monotonic()
                assert left > 0, f"the trial's clock did not reach {t_s} s in {timeout_s} s"
                msg = json.loads(ws.recv(timeout=left))
                if msg.get("type") == "state" and msg["t"] >= t_s:
                    return float(msg["t"])

    def log_text(self) -> str:
        return self.log.read_text(errors="replace")

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 20.0) -> int:
        """Ctrl-C (by default); the exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
                raise AssertionError(
                    f"arena serve did not stop on {sig}: {self.log_text()}"
                ) from None
        self.stopped = True
        return int(self.proc.returncode)


ServeFactory = Callable[..., Served]
T = TypeVar("T")


@pytest.fixture
def arena_serve(tmp_path: Path) -> Iterator[ServeFactory]:
    """``arena_serve(*args, exhibition=False)``: a running ``arena serve --port 0 --db ...``."""
    started: list[Served] = []

    def start(*args: str, exhibition: bool = False, db: Path | None = None) -> Served:
        n = len(started)
        db = db or tmp_path / f"arena{n}.sqlite3"
        log = tmp_path / f"serve{n}.log"
        extra: Sequence[str] = args if exhibition else ("--no-exhibition", *args)
        proc, url = start_serve_process(db, log, args=extra)
        s = Served(proc, url, db, log)
        started.append(s)
        return s

    yield start
    for s in started:
        if not s.stopped:
            s.stop()
        text = s.log_text()
        assert "Traceback" not in text, f"arena serve logged a traceback:\n{text}"


def run_async(coro: Coroutine[Any, Any, T]) -> T:
    """``asyncio.run`` in a thread of its own: Playwright's sync API holds this thread's loop."""
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        return pool.submit(asyncio.run, coro).result()
