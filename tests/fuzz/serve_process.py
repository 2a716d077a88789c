"""``arena serve`` as a process of its own for the fuzz runs: its log, its memory, its end.

The suite's fuzz tests and ``benchmarks/fuzz_server.py`` share it. The server's
stdout and stderr go to one log file; a traceback in it is a failure (a client's
bytes must never reach one), and so is any line that says a connection failed.
"""

from __future__ import annotations

import re
import signal
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from tests.loopback import start_serve_process

# Flags of a fuzz server: no exhibition (a quiet loop), warnings and errors logged.
BASE_ARGS = ("--no-exhibition", "--log-level", "warning")
# The budgets a spectator or a connection has (docs/server.md, "Security and limits"),
# raised so that every fuzzed message is read and answered for what it is, instead of
# `rate_limited` or a close for too many errors. The parsing a message meets is the same.
WIDE_LIMITS = (
    "watcher_messages_per_s=1000000",
    "watcher_message_burst=1000000",
    "watcher_bytes_per_s=1000000000",
    "watcher_byte_burst=1000000000",
    "max_errors=1000000000",
    "max_pings_per_s=1000000",
    "max_inputs_per_tick=1000000",
    "control_frames_per_s=1000000",  # the fuzzers put a ping between some fragments
)
# What a client's bytes must never produce in the server's log.
FAILURE_LINES = re.compile(r"Traceback \(most recent call last\)|connection to \S+ failed")
_CHAINED = ("Traceback", "During handling", "The above exception", "+", "|")


def wide_args(extra: Sequence[str] = ()) -> tuple[str, ...]:
    out = list(BASE_ARGS)
    for item in WIDE_LIMITS:
        out += ["--limit", item]
    return (*out, *extra)


@dataclass
class ServeProcess:
    proc: subprocess.Popen[bytes]
    url: str
    log: Path

    @property
    def port(self) -> int:
        return int(self.url.rsplit(":", 1)[1])

    def log_text(self) -> str:
        return self.log.read_text(errors="replace")

    def log_size(self) -> int:
        return self.log.stat().st_size

    def failures_since(self, offset: int) -> list[str]:
        """Log entries from byte ``offset`` on that a client must never cause: each traceback
        whole (up to its exception's line), or the line that says a connection failed."""
        with self.log.open("rb") as f:
            f.seek(offset)
            lines = f.read().decode(errors="replace").splitlines()
        out = []
        i = 0
        while i < len(lines):
            if not FAILURE_LINES.search(lines[i]):
                i += 1
                continue
            end = i + 1
            while end < len(lines) and (
                not lines[end].strip() or lines[end][0].isspace() or lines[end].startswith(_CHAINED)
            ):
                end += 1
            out.append("\n".join(lines[max(0, i - 2) : end + 1]))
            i = end + 1
        return out

    def rss_kib(self) -> int:
        """The server's resident memory now (``VmRSS`` of /proc), KiB."""
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
        raise RuntimeError("no VmRSS")

    def stop(self) -> int | None:
        """SIGTERM (the server's clean stop), then SIGKILL after 15 s; its exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode


def start(db: Path, log: Path, args: Sequence[str] = BASE_ARGS) -> ServeProcess:
    proc, url = start_serve_process(db, log, args=args)
    return ServeProcess(proc, url, log)
