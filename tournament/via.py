"""Through-the-server mode (``arena tournament --via URL``).

Every set becomes one lockstep match on a running server, created over REST
with two ``remote_agent`` seats, the set's seed as the match seed, the set's
trials and time limit. Both agents play from this process with
``agents.client`` (one asyncio task per seat, a fresh agent from the registry
for each seat), and the trials the server records are the set's results. The
server derives trial and agent seeds from the match seed as
``arena_core.rollout.iter_set`` does, so the outcomes equal the in-process
mode's for the same seeds, and the records, the JSON and the report are the
same.

What keeps them equal:
  - the tick is the same code (``arena_core.tick.play_tick``) in both, and so
    is the trial config: both read the seats' needs (``seat_needs``, exact
    sensing for the ``strategic`` keeper) and build it with
    ``arena_core.tick.trial_config``. Each set still checks the config the
    server reports (the ``trial_config`` of a spectator's ``welcome``) before
    its seats join: an agent registered only in this process, say, is a mere
    label to the server, and such a set is an error, not a different result;
  - the lockstep deadline is the protocol's longest (30 s): a missed input
    would change the trial, and a set the server reports misses for is an
    error too.
``workers`` matches are in flight at once; the agents all run on this
process's event loop, the server ticks in its own.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import json
import time
from collections.abc import Callable, Iterator
from typing import Any
from urllib.parse import urlsplit, urlunsplit

import httpx
from pydantic import ValidationError
from websockets.asyncio.client import connect

from agents.base import Agent
from agents.client import ClientError, RemoteSeat, ws_url
from agents.registry import make_agent
from arena_core.protocol import (
    PROTOCOL_VERSION,
    Clock,
    MatchCreate,
    SeatKind,
    SeatSpec,
    SensingSpec,
)
from arena_core.types import Role, TrialConfig
from server.match_config import trial_config_for
from tournament.plan import BackendError, SetTask, TournamentSpec, tasks_of
from tournament.sets import (
    BatchResult,
    SetFailure,
    SetRecord,
    d_star_series,
    guarded,
    set_config,
    templates_for,
)

LOCKSTEP_DEADLINE_S = 30.0  # the protocol's maximum: never decide a tick without an agent
HTTP_TIMEOUT_S = 30.0


class ViaError(BackendError):
    """The tournament cannot be played through this server: one line for the user."""


def base_url(url: str) -> str:
    """``http(s)://host:port[/prefix]`` of the server; ws:// and a trailing slash accepted."""
    parts = urlsplit(url)
    scheme = {"ws": "http", "wss": "https"}.get(parts.scheme, parts.scheme)
    if scheme not in ("http", "https") or not parts.netloc:
        raise ViaError(f"--via needs the server's address, like http://127.0.0.1:8000: {url!r}")
    return urlunsplit((scheme, parts.netloc, parts.path.rstrip("/"), "", ""))


def _headers(admin_token: str | None) -> dict[str, str]:
    return {} if admin_token is None else {"Authorization": f"Bearer {admin_token}"}


def match_spec(task: SetTask, striker: Agent, keeper: Agent, label: str = "") -> MatchCreate:
    """The lockstep match of one set; ViaError if the server cannot reproduce its config.

    The check is against this code's ``trial_config_for``: a server of another
    version could derive another config from the same body.
    """
    want = set_config(task, striker, keeper)
    for name in (task.striker, task.keeper):
        if len(name) > 64:  # the seat label is how the server knows the agent
            raise ViaError(f"agent name too long for a match seat (64 characters): {name!r}")
    try:
        spec = MatchCreate(
            trials=task.trials,
            clock=Clock.LOCKSTEP,
            seed=task.seed,
            time_limit_s=want.time_limit_s,
            # Exact sensing comes per seat, from the agent names, never for both robots.
            sensing=SensingSpec(
                opponent_delay_s=want.striker_sensing.opponent_delay_s, full_visibility=False
            ),
            striker=SeatSpec(kind=SeatKind.REMOTE_AGENT, agent=task.striker),
            keeper=SeatSpec(kind=SeatKind.REMOTE_AGENT, agent=task.keeper),
            label=label[:200],
            lockstep_deadline_s=LOCKSTEP_DEADLINE_S,
            intermission_s=0.0,
        )
    except ValidationError as e:
        raise ViaError(f"set {task.set_index}: not a valid match: {e.errors()[0]['msg']}") from None
    # The body does not say everything a trial depends on (noise levels per role, say):
    # refuse early what this code's server would play otherwise; ``_server_config`` then
    # checks the running server itself.
    diff = config_difference(want, _as_json(dataclasses.asdict(trial_config_for(spec))))
    if diff is not None:
        raise ViaError(
            f"the server would play {task.striker} vs {task.keeper} with another trial "
            f"config than in-process ({diff})"
        )
    return spec


def _as_json(obj: object) -> Any:
    return json.loads(json.dumps(obj))


def _flat(obj: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(obj, dict):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix.rstrip("."): obj}


def config_difference(want: TrialConfig, got: dict[str, Any]) -> str | None:
    """The first setting where the server's trial config (JSON) differs from ``want``."""
    mine, theirs = _flat(_as_json(dataclasses.asdict(want))), _flat(got)
    for key in sorted(set(mine) | set(theirs)):
        if mine.get(key, "(none)") != theirs.get(key, "(none)"):
            return (
                f"{key}: server {theirs.get(key, '(none)')}, in-process {mine.get(key, '(none)')}"
            )
    return None


async def _server_config(base: str, match_id: str) -> dict[str, Any]:
    """The trial config the server will play a match with, from a spectator's welcome."""
    url = ws_url(f"{base}/api/matches/{match_id}")
    async with connect(url, compression=None, open_timeout=HTTP_TIMEOUT_S) as ws:
        await ws.send(
            json.dumps({"type": "join", "role": "spectator", "client": "arena-tournament"})
        )
        welcome = json.loads(await asyncio.wait_for(ws.recv(), HTTP_TIMEOUT_S))
    if welcome.get("type") != "welcome" or not isinstance(welcome.get("trial_config"), dict):
        raise ViaError(f"match {match_id}: no welcome from the server: {str(welcome)[:200]}")
    config: dict[str, Any] = welcome["trial_config"]
    return config


def check_spec(spec: TournamentSpec) -> None:
    """Every pairing can be played through the server with the in-process outcomes."""
    seen: set[tuple[str, str]] = set()
    for task in tasks_of("check", spec):
        if (task.striker, task.keeper) not in seen:
            seen.add((task.striker, task.keeper))
            match_spec(
                task,
                make_agent(task.striker, Role.STRIKER, policies=True),
                make_agent(task.keeper, Role.KEEPER, policies=True),
            )


def check_server(url: str, admin_token: str | None = None) -> None:
    """The server answers and speaks our protocol version."""
    base = base_url(url)
    try:
        r = httpx.get(f"{base}/api/health", timeout=10.0, headers=_headers(admin_token))
    except httpx.HTTPError as e:
        raise ViaError(f"cannot reach the server at {base}: {e}") from None
    if r.status_code != 200:
        raise ViaError(f"{base}/api/health answered {r.status_code}; is this an arena server?")
    try:
        version = r.json().get("protocol_version")
    except ValueError:
        version = None
    if version != PROTOCOL_VERSION:
        raise ViaError(
            f"the server at {base} speaks protocol {version!r}; this client speaks "
            f"{PROTOCOL_VERSION}"
        )


def _detail(r: httpx.Response) -> str:
    try:
        d = r.json().get("detail", r.text)
    except ValueError:
        d = r.text
    return str(d).splitlines()[0] if str(d) else f"HTTP {r.status_code}"


async def _end(http: httpx.AsyncClient, match_id: str) -> None:
    """End a match we give up on, so it does not play on with neutral inputs."""
    with contextlib.suppress(httpx.HTTPError):  # the server is gone too: nothing left to stop
        await http.post(f"/api/matches/{match_id}/end")


async def _seats(seats: list[RemoteSeat]) -> list[Any]:
    """Run both seats; the first to fail cancels the other and its exception is raised."""
    jobs = [asyncio.create_task(s.run(), name=f"seat {s.role.value}") for s in seats]
    try:
        done, _ = await asyncio.wait(jobs, return_when=asyncio.FIRST_EXCEPTION)
        for j in jobs:
            if j in done and j.exception() is not None:
                raise j.exception()  # type: ignore[misc]
        return [j.result() for j in jobs]
    finally:
        for j in jobs:
            j.cancel()
        await asyncio.gather(*jobs, return_exceptions=True)


async def _d_star(
    http: httpx.AsyncClient, match_id: str, results: list[dict[str, Any]], every_s: float
) -> tuple[tuple[tuple[float, float], ...], ...]:
    out = []
    for r in results:
        got = await http.get(f"/api/matches/{match_id}/trials/{r['index']}/trace")
        if got.status_code != 200:
            raise ViaError(f"cannot read the trace of trial {r['index']}: {_detail(got)}")
        trace = got.json()["trace"]
        cols = trace["columns"]
        ti, di = cols.index("t"), cols.index("d_star")
        rows = trace["rows"]
        out.append(
            d_star_series(
                [row[ti] for row in rows], [row[di] for row in rows], every_s, r["kick_time_s"]
            )
        )
    return tuple(out)


async def play_set_via(http: httpx.AsyncClient, base: str, task: SetTask) -> SetRecord:
    """One set as a lockstep match on the server, both agents played from here."""
    start = time.perf_counter()
    striker = guarded(task.striker, Role.STRIKER, templates_for(task))
    keeper = guarded(task.keeper, Role.KEEPER)
    label = f"tournament {task.tournament} pairing {task.pairing} set {task.set_index}"
    spec = match_spec(task, striker.agent, keeper.agent, label)
    spec_config = set_config(task, striker.agent, keeper.agent)
    r = await http.post("/api/matches", json=spec.model_dump(mode="json", exclude_none=True))
    if r.status_code != 201:
        raise ViaError(f"the server refused the match: {_detail(r)}")
    info = r.json()
    match_id = info["id"]
    try:
        diff = config_difference(spec_config, await _server_config(base, match_id))
        if diff is not None:
            raise ViaError(
                f"the server would play this set with another trial config than in-process "
                f"({diff}); does it know the agents {task.striker!r} and {task.keeper!r}?"
            )
    except BaseException:
        await asyncio.shield(_end(http, match_id))
        raise
    url = f"{base}/api/matches/{match_id}"  # agents.client turns it into the ws:// address
    seats = [
        RemoteSeat(
            agent,
            url,
            role,
            info["seats"][role.value]["token"],
            client=f"arena-tournament/{name}",
        )
        for agent, role, name in (
            (striker, Role.STRIKER, task.striker),
            (keeper, Role.KEEPER, task.keeper),
        )
    ]
    try:
        s_res, k_res = await _seats(seats)
    except BaseException:
        await asyncio.shield(_end(http, match_id))
        raise
    got = await http.get(f"/api/matches/{match_id}")
    if got.status_code != 200:
        raise ViaError(f"cannot read match {match_id}: {_detail(got)}")
    final = got.json()
    if final["end_reason"] != "set complete" or len(s_res.results) != task.trials:
        raise ViaError(
            f"match {match_id} ended early ({final['end_reason']}) after "
            f"{len(s_res.results)} of {task.trials} trials"
        )
    if s_res.results != k_res.results or [x.get("index") for x in s_res.results] != list(
        range(task.trials)
    ):
        raise ViaError(f"match {match_id}: the two seats saw different trial records")
    if any(final["misses"].values()):
        raise ViaError(
            f"match {match_id}: the server counted missed inputs {final['misses']}, so its "
            "trials are not the in-process ones"
        )
    series = None
    if task.d_star_every_s is not None:
        series = await _d_star(http, match_id, s_res.results, task.d_star_every_s)
    return SetRecord(
        task.tournament,
        task.pairing,
        task.striker,
        task.keeper,
        task.set_index,
        task.seed,
        tuple(str(x["outcome"]) for x in s_res.results),
        tuple(s_res.results),
        series,
        time.perf_counter() - start,
    )


async def _play_all(
    tasks: list[SetTask],
    url: str,
    workers: int,
    take: Callable[[BatchResult], None],
    admin_token: str | None,
) -> None:
    base = base_url(url)
    todo: Iterator[SetTask] = iter(tasks)
    failed = asyncio.Event()

    async def worker(http: httpx.AsyncClient) -> None:
        # A failure stops new sets; sets already running finish and are stored.
        while not failed.is_set() and (task := next(todo, None)) is not None:
            try:
                record = await play_set_via(http, base, task)
            except ViaError as e:
                failed.set()
                take(BatchResult([], SetFailure.of(task, e, plain=True)))
                return
            except ClientError as e:
                failed.set()
                take(BatchResult([], SetFailure.of(task, ViaError(f"server: {e}"), plain=True)))
                return
            except Exception as e:  # an agent's crash, or the server gone: one line each
                failed.set()
                take(BatchResult([], SetFailure.of(task, e)))
                return
            take(BatchResult([record]))

    client = httpx.AsyncClient(base_url=base, timeout=HTTP_TIMEOUT_S, headers=_headers(admin_token))
    async with client as http, asyncio.TaskGroup() as group:
        for _ in range(max(1, min(workers, len(tasks)))):
            group.create_task(worker(http))


def play_all(
    tasks: list[SetTask],
    url: str,
    workers: int,
    take: Callable[[BatchResult], None],
    admin_token: str | None = None,
) -> None:
    """Play ``tasks`` through the server at ``url``, ``workers`` sets at a time; each finished
    set (or the first failure) goes to ``take`` as it ends."""
    if tasks:
        asyncio.run(_play_all(tasks, url, workers, take, admin_token))
