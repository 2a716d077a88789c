"""Realtime tick lateness and server memory while one client after another attacks.

    .venv/bin/python benchmarks/bench_server_abuse.py [--matches 8] [--seconds 8]
        [--attacks cost,malformed,pings,stalled,lockstep,annotations,nested,utf8,rest]
        [--stalled-seconds 40] [--recorded 400]
        [--rounds 1] [--quiet-seconds S] [--pin] [--attacker-address 127.0.0.2]
        [-- arena serve flags]

The server runs in its own process (``arena serve``, default limits) with
``--matches`` realtime agent matches (feint vs HAG, 50 Hz) and a spectator of
each. The attackers' websockets come from ``--attacker-address`` (127.0.0.2, a
loopback address standing for another machine on the LAN; 127.0.0.1, the
server's own machine, is exempt from the reconnect limits, so
``--attacker-address 127.0.0.1`` measures the server without them); each kind
of attack comes from an address of its own (cost from 127.0.0.2, malformed from
127.0.0.3, ...), as from another machine, so that the back-off one earns does not
refuse the next. Each phase
resets the server's tick statistics, runs for ``--seconds`` and reads them
back (``GET /api/stats``); a quiet phase comes first and last.
The attacks, from this process:

- cost: a seat's holder sends 48 KiB inputs with 5000 unknown keys, 150 a second
  (rejoining with its token whenever the server closes it);
- malformed: a spectator sends 100 malformed frames a second (reconnecting);
- pings: 4 connections send websocket pings as fast as they can, never reading
  the pongs (reconnecting when cut);
- stalled: 32 spectators join (the last 8 paced, within the reconnect limits'
  bursts of 30) and then never read (the phase lasts
  ``--stalled-seconds``: the server's buffers take a while to fill at a
  spectator's 20 KB/s, then the write timeout runs);
- lockstep: 2 lockstep matches of in-process agents (feint vs HAG), flat out (in
  the server's lockstep worker process; ``-- --lockstep-on-loop`` for the event
  loop, paced); a 1-trial one is played before the first phase, so that the worker
  is up; the attacker's column gives the worker's CPU (a share of one core);
- annotations: a seat's holder sends 8 annotations of 60 KB every tick;
- nested: a seat's holder sends 50 KB frames of objects nested 10 000 deep, 100 a
  second (each refused ``invalid`` before decoding; was a RecursionError);
- utf8: 4 raw sockets send text frames that are not UTF-8 as fast as they can
  (1007 each time, reconnecting);
- rest: one client reads ``GET /api/matches?limit=1000`` flat out, over
  ``--recorded`` (400) ended matches made before the first phase;
- burner: a control, not an attack: a process that only spins beside the server.
  On a loaded 2-core machine any busy process costs the ticks (the attackers' own
  CPU too), and this says how much.

Printed per phase: tick lateness p50/p99/p99.9/max, the server process's CPU
(a share of one core: what the attack costs it, whatever the machine's load)
and the same a realtime tick (``us/tk``: all its threads' CPU over its ticks),
this process's own CPU (``mine``: the attackers' and spectators' share of the
same 2 cores), the server's RSS at the phase's end and its growth since the
start, and what the attacker saw; then the median p99 of each kind of phase
against the median of the quiet phases. ``--rounds N`` repeats the attacks, each
after a quiet phase of its own, so that the shared machine's bursts of load
fall on quiet and attacked phases alike; with more than one round it also prints
the paired figures: each attacked phase less the mean of the two quiet phases
beside it (the load drifts over a run), the median of those, for the p99 and for
the server's CPU a tick. ``--quiet-seconds`` shortens the quiet phases, so that
more rounds are cheap.

``--pin``: the server (its threads) on the first CPU, this process (attackers,
spectators, the burner) and the server's lockstep worker on the others (the worker
is the server's, but with the server's one CPU it would take the ticks' core). The attackers
are Python on the server's 2 cores, competing with it for CPU as an attacker on
another machine does not (the spectators too: in a lab each is its own
machine). Pinned, what is left is the server's own cost and the kernel's (the
loopback's softirqs run where they are raised). Report both.
Targets: attacked p99 at most 1 ms above the quiet p99 (issue 23; it was 2 ms);
RSS growth over all phases under 64 MB.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import contextlib
import json
import os
import socket
import statistics
import struct
import sys
import time
from collections.abc import Awaitable, Callable, Coroutine
from typing import Any

import httpx
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidStatus

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from server_process import ServerProcess

from arena_cli.commands.serve import loop_factory

Counts = dict[str, int]
ATTACKER = {"address": "127.0.0.2", "base": "127.0.0.2"}  # --attacker-address


class Target:
    """The server process and its realtime matches' ids."""

    def __init__(self, srv: ServerProcess) -> None:
        self.srv = srv
        self.port, self.http, self.proc = srv.port, srv.http, srv.proc
        self.ws, self.create = srv.ws, srv.create
        self.ids: list[str] = []


def cpu_s(pid: int) -> float:
    """User and system CPU seconds of process ``pid`` so far."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def children_cpu_s(pid: int) -> float:
    """CPU seconds so far of the running child processes of ``pid`` (the lockstep worker)."""
    total = 0.0
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            kids = [int(k) for k in f.read().split()]
    except OSError:
        return 0.0
    for kid in kids:
        with contextlib.suppress(OSError):
            total += cpu_s(kid)
    return total


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for row in f:
            if row.startswith("VmRSS:"):
                return int(row.split()[1]) / 1024
    return float("nan")


def ws_frame(opcode: int, payload: bytes) -> bytes:
    """A masked client frame (RFC 6455 5.2), payload below 64 KiB."""
    n = len(payload)
    head = bytes([0x80 | opcode]) + (
        bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack("!H", n)
    )
    mask = os.urandom(4)
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


async def raw_ws(port: int, path: str, rcvbuf: int = 4096) -> socket.socket:
    """A websocket on a plain non-blocking socket, after its handshake."""
    loop = asyncio.get_running_loop()
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.setblocking(False)
    s.bind((ATTACKER["address"], 0))
    await loop.sock_connect(s, ("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    await loop.sock_sendall(
        s,
        (
            f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode(),
    )
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = await loop.sock_recv(s, 4096)  # the server sends nothing after its head
        if not chunk:
            s.close()
            raise ConnectionError("closed in the handshake")
        head += chunk
    if not head.startswith(b"HTTP/1.1 101"):
        s.close()
        raise Refused(head.split(b" ")[1].decode())
    return s


class Refused(ConnectionError):
    """The handshake was answered with this status (429: the reconnect limits)."""


def attacker_connect(url: str) -> Any:
    return connect(url, compression=None, max_queue=None, local_addr=(ATTACKER["address"], 0))


async def spectate(url: str, stop: asyncio.Event) -> None:
    async with connect(url, compression=None, max_queue=None) as ws:
        await ws.send(json.dumps({"type": "join", "role": "spectator"}))
        while not stop.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(ws.recv(), 1.0)


async def reconnecting(
    stop: asyncio.Event, counts: Counts, session: Callable[[], Awaitable[None]]
) -> None:
    """Runs ``session`` again each time the server closes it, until ``stop``."""
    while not stop.is_set():
        try:
            await session()
        except (Refused, InvalidStatus) as e:
            status = e.args[0] if isinstance(e, Refused) else e.response.status_code
            counts[f"refused {status}"] = counts.get(f"refused {status}", 0) + 1
            await asyncio.sleep(0.05)
        except (ConnectionClosed, ConnectionError, OSError):
            counts["closed by the server"] = counts.get("closed by the server", 0) + 1
            await asyncio.sleep(0.05)


def _count_errors(counts: Counts, text: str | bytes) -> None:
    if isinstance(text, str) and text.startswith('{"type":"error"'):
        code = json.loads(text)["code"]
        counts[code] = counts.get(code, 0) + 1


async def _drain(ws: ClientConnection, counts: Counts, stop: asyncio.Event) -> None:
    while not stop.is_set():
        _count_errors(counts, await ws.recv())


async def _paced(stop: asyncio.Event, rate: float, send: Callable[[], Awaitable[None]]) -> None:
    period, due = 1.0 / rate, time.monotonic()
    while not stop.is_set():
        await send()
        due += period
        await asyncio.sleep(max(0.0, due - time.monotonic()))


# --- the attacks ------------------------------------------------------------------------


async def attack_cost(srv: Target, stop: asyncio.Event, counts: Counts) -> None:
    m = srv.create(trials=1000, striker={"kind": "human"}, keeper={"kind": "agent", "agent": "hag"})
    token = m["seats"]["striker"]["token"]  # type: ignore[index]
    keys = ",".join(f'"k{i}":1' for i in range(5000))
    costly = '{"type":"input","seq":1,"tick":0,' + keys + "}"
    counts["message bytes"] = len(costly)

    async def session() -> None:
        async with attacker_connect(srv.ws(str(m["id"]))) as ws:
            await ws.send(json.dumps({"type": "join", "role": "striker", "token": token}))
            drain = asyncio.create_task(_drain(ws, counts, stop))

            async def one() -> None:
                await ws.send(costly)
                counts["sent"] = counts.get("sent", 0) + 1

            try:
                await _paced(stop, 150.0, one)
            finally:
                drain.cancel()

    await reconnecting(stop, counts, session)


async def attack_malformed(srv: Target, stop: asyncio.Event, counts: Counts) -> None:
    target = srv.ws(srv.ids[0])

    async def session() -> None:
        async with attacker_connect(target) as ws:
            await ws.send(json.dumps({"type": "join", "role": "spectator"}))
            drain = asyncio.create_task(_drain(ws, counts, stop))

            async def one() -> None:
                await ws.send('{"type": "input", "seq": ')
                counts["sent"] = counts.get("sent", 0) + 1

            try:
                await _paced(stop, 100.0, one)
            finally:
                drain.cancel()

    await reconnecting(stop, counts, session)


async def attack_pings(srv: Target, stop: asyncio.Event, counts: Counts) -> None:
    loop = asyncio.get_running_loop()
    burst = ws_frame(0x9, b"p" * 125) * 256

    async def session() -> None:
        s = await raw_ws(srv.port, f"/ws/matches/{srv.ids[0]}")
        try:
            while not stop.is_set():
                await loop.sock_sendall(s, burst)
                counts["ping bytes sent"] = counts.get("ping bytes sent", 0) + len(burst)
        finally:
            s.close()

    await asyncio.gather(*(reconnecting(stop, counts, session) for _ in range(4)))


async def attack_stalled(srv: Target, stop: asyncio.Event, counts: Counts) -> None:
    loop = asyncio.get_running_loop()
    join = ws_frame(0x1, b'{"type": "join", "role": "spectator"}')

    async def connections(c: httpx.AsyncClient) -> int:
        n: int = (await c.get(f"{srv.http}/api/health", timeout=30)).json()["connections"]
        return n

    async with httpx.AsyncClient() as c:
        before = await connections(c)
        socks = []
        for i in range(32):
            if i >= 24:  # within the reconnect limits (10 a second, bursts of 30)
                await asyncio.sleep(0.15)
            s = await raw_ws(srv.port, f"/ws/matches/{srv.ids[i % len(srv.ids)]}", rcvbuf=2048)
            await loop.sock_sendall(s, join)
            socks.append(s)
        counts["stalled spectators"] = len(socks)
        t0 = time.monotonic()
        most = 0
        while not stop.is_set():  # the server's own count of its websockets
            held = await connections(c) - before
            most = max(most, held)
            if most == len(socks) and held == 0:
                counts["all cut by the server after s"] = round(time.monotonic() - t0)
                break
            await asyncio.sleep(0.5)
        counts["still held at the end"] = max(0, await connections(c) - before)
    for s in socks:
        s.close()


async def attack_lockstep(srv: Target, stop: asyncio.Event, counts: Counts) -> None:
    spec = {
        "clock": "lockstep",
        "trials": 1000,
        "striker": {"kind": "agent", "agent": "feint"},
        "keeper": {"kind": "agent", "agent": "hag"},
    }
    ids = [str(srv.create(**spec)["id"]) for _ in range(2)]
    cpu0, t0 = children_cpu_s(srv.proc.pid), time.monotonic()
    await stop.wait()
    worker = (children_cpu_s(srv.proc.pid) - cpu0) / (time.monotonic() - t0)
    async with httpx.AsyncClient() as c:
        for mid in ids:
            info = (await c.post(f"{srv.http}/api/matches/{mid}/end", timeout=30)).json()
            counts["lockstep trials played"] = counts.get("lockstep trials played", 0) + len(
                info["results"]
            )
    counts["worker cpu %"] = round(100 * worker)


def warm_lockstep(srv: Target) -> None:
    """One agents-only lockstep trial played to its end: the lockstep worker is started
    (1.5 s of imports, longer on a busy machine) before the phases, not in the first."""
    m = srv.create(
        clock="lockstep",
        trials=1,
        striker={"kind": "agent", "agent": "feint"},
        keeper={"kind": "agent", "agent": "hag"},
    )
    with httpx.Client(timeout=30) as c:
        for _ in range(1200):
            if c.get(f"{srv.http}/api/matches/{m['id']}").json()["status"] == "ended":
                return
            time.sleep(0.1)


async def attack_annotations(srv: Target, stop: asyncio.Event, counts: Counts) -> None:
    m = srv.create(trials=1000, striker={"kind": "human"}, keeper={"kind": "agent", "agent": "hag"})
    token = m["seats"]["striker"]["token"]  # type: ignore[index]
    note = json.dumps({"type": "annotation", "tick": 0, "data": {"x": "a" * 60_000}})

    async def session() -> None:
        async with attacker_connect(srv.ws(str(m["id"]))) as ws:
            await ws.send(json.dumps({"type": "join", "role": "striker", "token": token}))
            drain = asyncio.create_task(_drain(ws, counts, stop))

            async def eight() -> None:
                for _ in range(8):
                    await ws.send(note)
                counts["sent"] = counts.get("sent", 0) + 8

            try:
                await _paced(stop, 50.0, eight)
            finally:
                drain.cancel()

    await reconnecting(stop, counts, session)


async def attack_nested(srv: Target, stop: asyncio.Event, counts: Counts) -> None:
    """A seat's holder sends 50 KB frames of objects nested 10 000 deep, 100 a second."""
    m = srv.create(trials=1000, striker={"kind": "human"}, keeper={"kind": "agent", "agent": "hag"})
    token = m["seats"]["striker"]["token"]  # type: ignore[index]
    nested = '{"a":' * 10_000 + "1" + "}" * 10_000

    async def session() -> None:
        async with attacker_connect(srv.ws(str(m["id"]))) as ws:
            await ws.send(json.dumps({"type": "join", "role": "striker", "token": token}))
            drain = asyncio.create_task(_drain(ws, counts, stop))

            async def one() -> None:
                await ws.send(nested)
                counts["sent"] = counts.get("sent", 0) + 1

            try:
                await _paced(stop, 100.0, one)
            finally:
                drain.cancel()

    await reconnecting(stop, counts, session)


async def attack_utf8(srv: Target, stop: asyncio.Event, counts: Counts) -> None:
    """4 raw sockets, each sending a text frame that is not UTF-8 right after its join, then
    reading to the server's close (1007) and connecting again: a line in the log each, before."""
    loop = asyncio.get_running_loop()
    join = ws_frame(0x1, b'{"type": "join", "role": "spectator"}')
    bad = ws_frame(0x1, b'{"type": "ping", "id": 1, "x": "\xff\xfe"}')

    async def session() -> None:
        s = await raw_ws(srv.port, f"/ws/matches/{srv.ids[0]}")
        try:
            await loop.sock_sendall(s, join + bad)
            counts["bad frames sent"] = counts.get("bad frames sent", 0) + 1
            got = b""
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(5.0):
                    while chunk := await loop.sock_recv(s, 65536):
                        got += chunk
            if b"\x88" in got and b"\x03\xef" in got:  # a close frame with 1007
                counts["closed 1007"] = counts.get("closed 1007", 0) + 1
        finally:
            s.close()

    await asyncio.gather(*(reconnecting(stop, counts, session) for _ in range(4)))


async def attack_rest(srv: Target, stop: asyncio.Event, counts: Counts) -> None:
    """GET /api/matches?limit=1000 flat out (one request after the other on a keep-alive
    connection), as a lobby that polls hard would, over the ``--recorded`` matches of the
    records. A raw socket, its answers read by their Content-Length and never parsed: an
    HTTP library's own CPU (httpx: some milliseconds a request, with the JSON) on this
    same 2-core machine slowed the server's ticks more than the server's work did."""
    loop = asyncio.get_running_loop()
    request = (
        f"GET /api/matches?limit=1000 HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n\r\n"
    ).encode()

    async def session() -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setblocking(False)
        s.bind((ATTACKER["address"], 0))
        await loop.sock_connect(s, ("127.0.0.1", srv.port))
        buf = b""
        try:
            while not stop.is_set():
                await loop.sock_sendall(s, request)
                while b"\r\n\r\n" not in buf:
                    chunk = await loop.sock_recv(s, 1 << 16)
                    if not chunk:
                        raise ConnectionError("closed by the server")
                    buf += chunk
                head, _, buf = buf.partition(b"\r\n\r\n")
                status = head.split(b" ", 2)[1].decode()
                size = next(
                    int(line.split(b":", 1)[1])
                    for line in head.split(b"\r\n")
                    if line.lower().startswith(b"content-length:")
                )
                while len(buf) < size:
                    chunk = await loop.sock_recv(s, 1 << 16)
                    if not chunk:
                        raise ConnectionError("closed by the server")
                    buf += chunk
                counts[f"HTTP {status}"] = counts.get(f"HTTP {status}", 0) + 1
                if status == "200":
                    counts["KB a listing"] = size // 1024
                buf = buf[size:]
        finally:
            s.close()

    await reconnecting(stop, counts, session)


async def attack_burner(srv: Target, stop: asyncio.Event, counts: Counts) -> None:
    """Not an attack, a control: one process that only spins, on this machine. What the
    server's ticks lose to any busy process beside them (an attacker's own CPU included)."""
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-c", "while True: pass", stdout=asyncio.subprocess.DEVNULL
    )
    try:
        await stop.wait()
    finally:
        proc.kill()
        await proc.wait()
    counts["spun"] = 1


def record_matches(srv: Target, n: int) -> None:
    """``n`` recorded (ended) matches, for the listing that ``rest`` reads."""
    with httpx.Client(timeout=30) as c:
        have = len(c.get(f"{srv.http}/api/matches", params={"limit": 1000}).json())
        for i in range(max(0, n - have)):
            m = srv.create(trials=1, striker={"kind": "human"}, label=f"recorded {i}")
            c.post(f"{srv.http}/api/matches/{m['id']}/end")
        # the server makes an ended match's JSON once (428 ms for 400, in a worker thread):
        # made here, so that the phases measure the polling, not the first listing
        c.get(f"{srv.http}/api/matches", params={"limit": 1000})


ATTACKS: dict[str, Callable[[Target, asyncio.Event, Counts], Coroutine[Any, Any, None]]] = {
    "cost": attack_cost,
    "malformed": attack_malformed,
    "pings": attack_pings,
    "stalled": attack_stalled,
    "lockstep": attack_lockstep,
    "annotations": attack_annotations,
    "nested": attack_nested,
    "utf8": attack_utf8,
    "rest": attack_rest,
    "burner": attack_burner,
}


# --- phases -----------------------------------------------------------------------------


def attacker_address(base: str, attack: str) -> str:
    """Each attack from a loopback address of its own (127.0.0.2, .3, ...): the back-off
    one attack earns its address (say the ping flood's 30 s) is not the next one's.
    127.0.0.1 (exempt) and other addresses stay as given."""
    head, _, last = base.rpartition(".")
    if not base.startswith("127.") or base == "127.0.0.1" or not last.isdigit():
        return base
    return f"{head}.{int(last) + list(ATTACKS).index(attack)}"


async def phase(srv: Target, seconds: float, attack: str | None) -> dict[str, Any]:
    stop = asyncio.Event()
    counts: Counts = {}
    task: asyncio.Task[None] | None = None
    if attack is not None:
        ATTACKER["address"] = attacker_address(ATTACKER["base"], attack)
        task = asyncio.create_task(ATTACKS[attack](srv, stop, counts))
        await asyncio.sleep(0.5)  # the attack under way before the figures start
    async with httpx.AsyncClient() as c:
        await c.post(f"{srv.http}/api/stats/reset")
        cpu0, me0, t0 = cpu_s(srv.proc.pid), time.process_time(), time.monotonic()
        await asyncio.sleep(seconds)
        stats: dict[str, Any] = (await c.get(f"{srv.http}/api/stats", timeout=30)).json()
        wall = time.monotonic() - t0
        stats["cpu"] = (cpu_s(srv.proc.pid) - cpu0) / wall
        stats["attacker_cpu"] = (time.process_time() - me0) / wall
        stats["wall"] = wall
    stop.set()
    if task is not None:
        try:
            await asyncio.wait_for(task, 30)
        except (TimeoutError, Exception) as e:  # an attack's own failure is a figure too
            counts[f"attacker stopped: {type(e).__name__}"] = 1
    stats["rss_mb"] = rss_mb(srv.proc.pid)
    stats["counts"] = counts
    return stats


def start_server(args: argparse.Namespace) -> ServerProcess:
    """``arena serve``; with ``--pin``, on the first CPU (its threads inherit it; its
    lockstep worker is moved off it once started: ``move_children_off``) and this process
    (the attackers, the spectators, the burner) on the others, as an attacker on another
    machine would be."""
    if not args.pin:
        return ServerProcess(args.serve)
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        raise SystemExit("--pin needs two CPUs at least")
    os.sched_setaffinity(0, {cpus[0]})  # the server inherits it at its fork
    try:
        process = ServerProcess(args.serve)
    finally:
        os.sched_setaffinity(0, set(cpus[1:]))
    print(f"pinned: the server on CPU {cpus[0]}, the attackers and spectators on {cpus[1:]}")
    return process


def move_children_off(pid: int) -> list[int]:
    """The server's child processes (the lockstep worker), every thread of each, onto the
    CPUs this process has (with ``--pin``, all but the server's): a worker with a core of
    its own, as on a server machine of more than one core, not sharing the server's one."""
    cpus = os.sched_getaffinity(0)
    with open(f"/proc/{pid}/task/{pid}/children") as f:
        kids = [int(k) for k in f.read().split()]
    for kid in kids:
        for task in os.listdir(f"/proc/{kid}/task"):
            with contextlib.suppress(OSError):
                os.sched_setaffinity(int(task), cpus)
    return sorted(cpus)


def paired(results: list[tuple[str, dict[str, Any]]], i: int, key: str) -> float:
    """Phase ``i``'s ``key`` less the mean of the quiet phases on either side of it (the
    nearest before and after): the machine's load drifts over a run, a neighbour less."""
    nearest = []
    for step in (-1, 1):
        j = i + step
        while 0 <= j < len(results) and results[j][0] != "quiet":
            j += step
        if 0 <= j < len(results):
            nearest.append(results[j][1][key])
    value: float = results[i][1][key]
    return value - statistics.fmean(nearest) if nearest else float("nan")


def us_a_tick(s: dict[str, Any]) -> float:
    """The server process's CPU a realtime tick (all its threads), in microseconds."""
    ticks = s.get("ticks", 0)
    return 1e6 * s["cpu"] * s["wall"] / ticks if ticks else float("nan")


async def main(args: argparse.Namespace) -> None:
    load0 = os.getloadavg()[0]
    process = start_server(args)
    srv = Target(process)
    stop = asyncio.Event()
    try:
        for i in range(args.matches):
            m = srv.create(
                trials=1000,
                seed=i,
                intermission_s=0.5,
                striker={"kind": "agent", "agent": "feint"},
                keeper={"kind": "agent", "agent": "hag"},
            )
            srv.ids.append(str(m["id"]))
        if "rest" in args.attacks.split(","):
            record_matches(srv, args.recorded)
        if "lockstep" in args.attacks.split(","):
            warm_lockstep(srv)
            if args.pin:
                print(f"pinned: the lockstep worker on {move_children_off(srv.proc.pid)}")
        watchers = [asyncio.create_task(spectate(srv.ws(i), stop)) for i in srv.ids]
        await asyncio.sleep(3.0)  # warm up
        rss0 = rss_mb(srv.proc.pid)
        print(
            f"server abuse: {args.matches} realtime matches (feint vs HAG, 50 Hz) and a "
            f"spectator each, {args.seconds:.0f} s a phase, {os.cpu_count()} cores; "
            f"RSS {rss0:.0f} MB after warm-up; attackers from {ATTACKER['base']}"
            " (each attack from the next address up)"
        )
        print(
            f"  {'phase':12s} {'p50 ms':>7s} {'p99 ms':>7s} {'p99.9 ms':>8s} {'max ms':>7s} "
            f"{'ticks':>6s} {'cpu':>5s} {'us/tk':>6s} {'mine':>5s} {'RSS MB':>7s} "
            f"{'growth':>7s}   attacker"
        )
        results = []
        attacks = args.attacks.split(",")
        # with --rounds: quiet, attack, quiet, attack, ...: the machine's own bursts of
        # load fall on quiet and attacked phases alike, and the medians are compared
        order = ["quiet"] if args.rounds == 1 else []
        for _ in range(args.rounds):
            for name in attacks:
                order += [name] if args.rounds == 1 else ["quiet", name]
        order.append("quiet")
        for name in order:
            seconds = args.stalled_seconds if name == "stalled" else args.seconds
            if name == "quiet" and args.quiet_seconds is not None:
                seconds = args.quiet_seconds
            s = await phase(srv, seconds, None if name == "quiet" else name)
            results.append((name, s))
            seen = ", ".join(f"{k} {v}" for k, v in s["counts"].items())
            nan = float("nan")
            p50, p99 = s.get("p50_ms", nan), s.get("p99_ms", nan)
            p999, top = s.get("p999_ms", nan), s.get("max_ms", nan)
            us_tick = us_a_tick(s)
            print(
                f"  {name:12s} {p50:7.3f} {p99:7.3f} {p999:8.3f} {top:7.2f} "
                f"{s.get('ticks', 0):6.0f} {s['cpu']:5.2f} {us_tick:6.0f} "
                f"{s['attacker_cpu']:5.2f} {s['rss_mb']:7.1f} "
                f"{s['rss_mb'] - rss0:+7.1f}   {seen}",
                flush=True,
            )

        for s in (s for _, s in results):
            s["us_tick"] = us_a_tick(s)

        def median_of(name: str, key: str = "p99_ms") -> float:
            return statistics.median(s[key] for n, s in results if n == name)

        def median_paired(name: str, key: str) -> float:
            return statistics.median(
                paired(results, i, key) for i, (n, _) in enumerate(results) if n == name
            )

        quiet = median_of("quiet")
        quiets = [s["p99_ms"] for n, s in results if n == "quiet"]
        print(
            f"  median p99: quiet {quiet:.2f} ms ({len(quiets)} phases, "
            f"{min(quiets):.2f}-{max(quiets):.2f})",
            end="",
        )
        for name in attacks:
            print(f"; {name} {median_of(name):.2f} ({median_of(name) - quiet:+.2f})", end="")
        print(" ms (target <= +1 ms)")
        if len(quiets) > 2:  # each attacked phase against the quiet phases beside it
            print(
                "  paired (each phase less the mean of the quiet phases either side, median): "
                + "; ".join(f"{n} {median_paired(n, 'p99_ms'):+.2f}" for n in attacks)
                + " ms p99; server CPU a tick "
                + "; ".join(f"{n} {median_paired(n, 'us_tick'):+.0f}" for n in attacks)
                + " us"
            )
        growth = max(s["rss_mb"] for _, s in results) - rss0
        print(
            f"  RSS growth {growth:.1f} MB (target < 64 MB); load average {load0:.2f} "
            f"before, {os.getloadavg()[0]:.2f} after; pinned: {args.pin}"
        )
        stop.set()
        await asyncio.gather(*watchers, return_exceptions=True)
    finally:
        process.close()


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--matches", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--attacks", default=",".join(ATTACKS))
    ap.add_argument("--stalled-seconds", type=float, default=40.0)
    ap.add_argument(
        "--recorded", type=int, default=400, help="recorded matches the rest attack lists"
    )
    ap.add_argument(
        "--rounds", type=int, default=1, help="attacks repeated, each after a quiet phase"
    )
    ap.add_argument(
        "--attacker-address",
        default=ATTACKER["address"],
        help="the first attack's source address, the next attack's one up (127.0.0.1, "
        "exempt from the reconnect limits, for all)",
    )
    ap.add_argument(
        "--quiet-seconds",
        type=float,
        default=None,
        help="the quiet phases' length (default: --seconds); shorter makes more rounds cheap",
    )
    ap.add_argument(
        "--pin",
        action="store_true",
        help="the server on the first CPU, this process (attackers, spectators) on the "
        "others, as an attacker on another machine would be",
    )
    ap.add_argument("serve", nargs="*", help="extra arena serve flags (after --)")
    a = ap.parse_args()
    ATTACKER["address"] = ATTACKER["base"] = a.attacker_address
    with asyncio.Runner(loop_factory=loop_factory("auto")) as runner:
        runner.run(main(a))
