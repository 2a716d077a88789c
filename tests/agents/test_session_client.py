"""agents.session_client against a real server on loopback (uvicorn in a thread, SQLite).

A seat dropped mid-trial resumes with no tick lost or taken twice; a final close
(a wrong token, another connection taking the seat, no such match) stops the
retries at once; the back-off grows while the server cannot be reached and starts
again from its first step after a join.
"""

from __future__ import annotations

import asyncio
import json
import random
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import httpx
import pytest
from websockets.exceptions import ConnectionClosed

from agents.session_client import Backoff, SessionClient, SessionRefused
from arena_core.protocol import CloseCode, ErrorCode
from arena_core.types import Role

GRACE_S = 5.0


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, str]]:
    """(http base, ws base) of a real match server."""
    from server.app import create_app
    from server.settings import ServerSettings
    from tests.loopback import serve_in_thread

    db = tmp_path_factory.mktemp("session") / "arena.sqlite3"
    app = create_app(ServerSettings(db_path=db, static_dir=None, grace_s=GRACE_S))
    port, uv, thread = serve_in_thread(app, timeout_s=10)
    try:
        yield f"http://127.0.0.1:{port}", f"ws://127.0.0.1:{port}"
    finally:
        uv.should_exit = True
        thread.join(10)


def create(http: str, **spec: Any) -> dict[str, Any]:
    body = {
        "trials": 1,
        "clock": "lockstep",
        "seed": 5,
        "time_limit_s": 30.0,
        "striker": {"kind": "remote_agent", "agent": "corner"},
        "keeper": {"kind": "agent", "agent": "hag"},
        "intermission_s": 0.0,
    } | spec
    r = httpx.post(f"{http}/api/matches", json=body, timeout=10)
    assert r.status_code == 201, r.text
    return dict(r.json())


def dx_for(tick: int) -> float:
    """A different command each tick, so that a lost or misplaced input shows."""
    return ((tick * 7) % 11 - 5) / 5


@dataclass
class Played:
    """What one striker client saw: per join, the welcome's snapshot and the frames after it."""

    session: SessionClient
    snapshots: list[Any] = field(default_factory=list)  # (tick, in_trial, last_seq) per join
    sent: dict[int, list[tuple[int, float]]] = field(default_factory=dict)  # tick -> (seq, dx)
    observed: list[list[int]] = field(default_factory=list)  # observation ticks, per join
    states: list[dict[str, Any]] = field(default_factory=list)
    errors: list[dict[str, Any]] = field(default_factory=list)


async def play_striker(url: str, token: str, drop_after: int, frames_after: int) -> Played:
    """Answer every observation with ``dx_for(tick)``; cut the connection once, just after
    answering tick ``drop_after``; leave ``frames_after`` observations after the rejoin."""
    session = SessionClient(url, Role.STRIKER, token, "test-session", with_state=True)
    played = Played(session)

    async def answer(tick: int) -> None:
        seq = session.next_seq()
        played.sent.setdefault(tick, []).append((seq, dx_for(tick)))
        action = {"dx": dx_for(tick), "dy": 0.0, "dtheta": 0.0, "kick": False}
        await link.ws.send(
            json.dumps({"type": "input", "seq": seq, "tick": tick, "action": action})
        )

    async with session:
        async for link in session:
            snap = link.welcome.snapshot
            played.snapshots.append((snap.tick, snap.in_trial, snap.last_seq))
            played.observed.append([])
            try:
                if snap.in_trial and snap.observation is not None:
                    await answer(snap.tick)
                while True:
                    msg = json.loads(await link.ws.recv())
                    if msg["type"] == "state":
                        played.states.append(msg)
                    elif msg["type"] == "error":
                        played.errors.append(msg)
                    elif msg["type"] == "observation":
                        played.observed[-1].append(msg["tick"])
                        await answer(msg["tick"])
                        if session.joins == 1 and msg["tick"] == drop_after:
                            session.drop()
                        if session.joins == 2 and len(played.observed[-1]) == frames_after:
                            await session.close("done")
                            return played
            except ConnectionClosed:
                continue
    return played


def drop_and_resume(server: tuple[str, str]) -> Played:
    http, ws = server
    # A long trial: with the seat away, a lockstep match goes on without it (as fast as
    # HAG plays), and it must still be on when the seat comes back.
    m = create(http, time_limit_s=600.0)
    url, token = f"{ws}/ws/matches/{m['id']}", m["seats"]["striker"]["token"]
    played = asyncio.run(asyncio.wait_for(play_striker(url, token, 20, 30), 60))
    httpx.post(f"{http}/api/matches/{m['id']}/end", timeout=10)
    return played


def test_a_dropped_seat_resumes_its_numbering_and_frames(server: tuple[str, str]) -> None:
    p = drop_and_resume(server)
    assert p.session.joins == 2 and p.session.attempts == 1
    (_, _, none), (resumed_at, in_trial, last_seq) = p.snapshots
    assert none is None and in_trial
    # The numbering goes on above what the server took: nothing refused, nothing taken twice.
    assert p.errors == [] and p.session.errors == []
    seqs = [seq for tick in sorted(p.sent) for seq, _ in p.sent[tick]]
    assert seqs == list(range(1, len(seqs) + 1))
    before, after = p.observed
    assert last_seq in (before.index(20) + 1, before.index(20))  # the input for 20, or not yet
    # No frame lost or repeated on either side of the drop: consecutive, and after the
    # welcome's own tick.
    assert before == list(range(21))
    assert after == list(range(resumed_at + 1, resumed_at + 31))
    # The server applied each input answering a frame at the next step: every state frame
    # of the resumed connection (after its first) carries the action sent for its tick - 1.
    resumed = [s for s in p.states if s["tick"] > resumed_at + 1]
    assert [s["tick"] for s in resumed][:28] == list(range(resumed_at + 2, resumed_at + 30))
    for state in resumed:
        ((seq, dx),) = p.sent[state["tick"] - 1]
        assert state["ack_seq"]["striker"] == seq
        assert state["actions"]["striker"]["dx"] == pytest.approx(dx)


def test_the_answer_to_the_welcomes_observation_is_applied(server: tuple[str, str]) -> None:
    p = drop_and_resume(server)
    resumed_at = p.snapshots[1][0]
    ((seq, dx),) = p.sent[resumed_at]
    (state,) = [s for s in p.states if s["tick"] == resumed_at + 1]
    assert state["ack_seq"]["striker"] == seq
    assert state["actions"]["striker"]["dx"] == pytest.approx(dx)


def test_a_wrong_token_is_final_at_once(server: tuple[str, str]) -> None:
    http, ws = server
    m = create(http)

    async def join() -> None:
        async with SessionClient(f"{ws}/ws/matches/{m['id']}", Role.STRIKER, "wrong") as s:
            async for _ in s:
                raise AssertionError("joined with a wrong token")

    with pytest.raises(SessionRefused) as e:
        asyncio.run(asyncio.wait_for(join(), 20))
    assert e.value.code == CloseCode.BAD_TOKEN
    assert e.value.error is not None and e.value.error.code is ErrorCode.BAD_TOKEN
    assert str(e.value).startswith("the server refused to join: bad_token")


def test_no_such_match_is_final_at_once(server: tuple[str, str]) -> None:
    _, ws = server
    session = SessionClient(f"{ws}/ws/matches/m_nope", "spectator")

    async def join() -> None:
        async with session:
            async for _ in session:
                raise AssertionError("joined a match that does not exist")

    with pytest.raises(SessionRefused) as e:
        asyncio.run(asyncio.wait_for(join(), 20))
    assert e.value.code == CloseCode.MATCH_NOT_FOUND and session.attempts == 0
    assert e.value.error is not None and e.value.error.code is ErrorCode.MATCH_NOT_FOUND


def test_a_seat_taken_by_another_connection_stops_the_first(server: tuple[str, str]) -> None:
    http, ws = server
    m = create(http, time_limit_s=30.0)
    url, token = f"{ws}/ws/matches/{m['id']}", m["seats"]["striker"]["token"]
    first = SessionClient(url, Role.STRIKER, token, "first")
    second = SessionClient(url, Role.STRIKER, token, "second")

    async def hold(session: SessionClient, joined: asyncio.Event) -> None:
        async with session:
            async for link in session:
                joined.set()
                try:
                    while True:
                        await link.ws.recv()
                except ConnectionClosed:
                    continue

    async def main() -> BaseException | None:
        first_in, second_in = asyncio.Event(), asyncio.Event()
        task = asyncio.create_task(hold(first, first_in))
        await first_in.wait()
        other = asyncio.create_task(hold(second, second_in))
        await second_in.wait()
        error = await asyncio.wait_for(asyncio.gather(task, return_exceptions=True), 20)
        await second.close("done")
        await asyncio.wait_for(other, 20)
        return error[0]

    error = asyncio.run(asyncio.wait_for(main(), 40))
    assert isinstance(error, SessionRefused) and error.code == CloseCode.REPLACED
    assert first.attempts == 0 and first.joins == 1  # never tried again
    assert second.joins == 1


class Gate:
    """A TCP forwarder to the server that can be shut (connections refused, open ones cut)."""

    def __init__(self, target_port: int) -> None:
        self.target_port = target_port
        self.port = 0
        self.server: asyncio.Server | None = None
        self.writers: set[asyncio.StreamWriter] = set()

    async def open(self) -> None:
        self.server = await asyncio.start_server(self._client, "127.0.0.1", self.port)
        self.port = self.server.sockets[0].getsockname()[1]

    async def shut(self) -> None:
        assert self.server is not None
        self.server.close()
        for w in self.writers:
            w.transport.abort()
        self.writers.clear()
        await self.server.wait_closed()

    async def _client(self, r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        ur, uw = await asyncio.open_connection("127.0.0.1", self.target_port)
        self.writers |= {w, uw}

        async def pipe(src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
            try:
                while data := await src.read(65536):
                    dst.write(data)
                    await dst.drain()
            except (ConnectionError, OSError):
                pass
            finally:
                dst.transport.abort()

        await asyncio.gather(pipe(r, uw), pipe(ur, w))


def test_back_off_grows_while_refused_and_starts_again_after_a_join(
    server: tuple[str, str],
) -> None:
    http, ws = server
    m = create(http, time_limit_s=30.0)
    backoff = Backoff(first_s=0.05, factor=2.0, max_s=0.4, jitter=0.5)

    async def main() -> SessionClient:
        gate = Gate(int(ws.rsplit(":", 1)[1]))
        await gate.open()
        await gate.shut()  # the port is known, and refused from now on
        changed = asyncio.Event()
        session = SessionClient(
            f"ws://127.0.0.1:{gate.port}/ws/matches/{m['id']}",
            "spectator",
            backoff=backoff,
            first_join_for_s=float("inf"),
            rng=random.Random(7),
            on_status=lambda state, detail: changed.set(),
        )

        async def until(done: Callable[[], bool]) -> None:
            while not done():
                changed.clear()
                await changed.wait()

        async def watch() -> None:
            async with session:
                async for link in session:
                    if session.joins == 1:
                        await gate.shut()  # cut the joined connection; refuse again
                    else:
                        return  # the second join: done
                    try:
                        while True:
                            await link.ws.recv()
                    except ConnectionClosed:
                        continue

        task = asyncio.create_task(watch())
        await until(lambda: session.attempts >= 5)  # five refused attempts in a row
        await gate.open()
        await until(lambda: session.attempts >= 8)  # joined, cut: three more refused
        await gate.open()
        await asyncio.wait_for(task, 20)
        await gate.shut()
        return session

    session = asyncio.run(asyncio.wait_for(main(), 60))
    waits = list(session.waits)
    assert session.joins == 2
    steps = [0.05, 0.1, 0.2, 0.4, 0.4]  # first_s doubling up to max_s
    for wait, step in zip(waits[:5], steps, strict=True):
        assert step / 2 <= wait <= step  # jittered within [(1 - jitter) d, d]
    assert waits[3] > waits[1] > waits[0]  # it grew while refused
    # after the join, the drop starts the back-off again from its first step
    after = waits[5:]
    assert len(after) == session.attempts - 5 >= 3
    for wait, step in zip(after[:3], steps[:3], strict=True):
        assert step / 2 <= wait <= step


def test_a_429_handshake_waits_its_retry_after() -> None:
    """A server that answers every handshake 429 with Retry-After: 1 (as the arena server
    does past its reconnect limit) is tried again no sooner than that."""
    answered: list[bytes] = []

    async def refuse(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        answered.append(await r.readuntil(b"\r\n\r\n"))
        w.write(b"HTTP/1.1 429 Too Many Requests\r\nRetry-After: 1\r\nContent-Length: 0\r\n\r\n")
        await w.drain()
        w.close()

    async def main() -> SessionClient:
        server = await asyncio.start_server(refuse, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        stop = asyncio.Event()
        session = SessionClient(
            f"ws://127.0.0.1:{port}/ws/matches/m_1",
            "spectator",
            stop=stop,
            backoff=Backoff(first_s=0.01, max_s=0.01),
            first_join_for_s=float("inf"),
            on_status=lambda state, _: stop.set() if len(answered) >= 2 else None,
        )
        async with session:
            async for _ in session:
                raise AssertionError("joined through a 429")
        server.close()
        await server.wait_closed()
        return session

    session = asyncio.run(asyncio.wait_for(main(), 20))
    assert len(answered) >= 2 and session.joins == 0
    assert list(session.waits)[:2] == [1.0, 1.0]  # not the 0.01 s of the back-off


def test_backoff_delays_double_up_to_the_cap_within_the_jitter() -> None:
    delays = Backoff(first_s=0.2, factor=2.0, max_s=2.0, jitter=0.5).delays(random.Random(1))
    got = [next(delays) for _ in range(8)]
    for d, step in zip(got, [0.2, 0.4, 0.8, 1.6, 2.0, 2.0, 2.0, 2.0], strict=True):
        assert step * 0.5 <= d <= step
    no_jitter = Backoff(first_s=0.2, jitter=0.0).delays(random.Random(1))
    assert [next(no_jitter) for _ in range(5)] == [0.2, 0.4, 0.8, 1.6, 2.0]
