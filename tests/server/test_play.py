"""Matches played over a real server: both clocks, spectators, the records, the seeds."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import httpx

from agents.client import RemoteSeat
from agents.registry import make_agent
from arena_core.protocol import MatchCreate
from arena_core.rollout import agent_seed, iter_set
from arena_core.types import Role, TrialConfig
from server.match_config import trial_config_for
from tests.server.conftest import LiveServer, recv_json, recv_until, send, ws_connect
from tournament.sets import config_for

QUICK = {"time_limit_s": 12.0}


def _roundtrip(obj: object) -> Any:
    return json.loads(json.dumps(obj))


def test_health_and_agents(live: LiveServer) -> None:
    h = httpx.get(f"{live.http}/api/health").json()
    assert h["status"] == "ok" and h["protocol_version"] == 1
    assert {"hag", "feint", "corner"} <= set(httpx.get(f"{live.http}/api/agents").json())
    assert httpx.get(f"{live.http}/openapi.json").status_code == 200
    assert "Shaping Arena" in httpx.get(f"{live.http}/").text


def test_lockstep_over_the_network_equals_in_process(live: LiveServer) -> None:
    """Both seats remote (feint, and the annotating strategic keeper): same trials as iter_set."""
    seed, trials = 7, 3
    m = live.create(
        trials=trials,
        clock="lockstep",
        seed=seed,
        striker={"kind": "remote_agent", "agent": "feint"},
        keeper={"kind": "remote_agent", "agent": "strategic"},
        **QUICK,
    )
    url = live.ws(m["id"])

    async def play() -> Any:
        s = RemoteSeat(make_agent("feint"), url, Role.STRIKER, m["seats"]["striker"]["token"])
        k = RemoteSeat(make_agent("strategic"), url, Role.KEEPER, m["seats"]["keeper"]["token"])
        return await asyncio.gather(s.run(), k.run())

    s_res, k_res = asyncio.run(asyncio.wait_for(play(), 60))
    # the in-process runner's config: exact sensing for the strategic keeper, which asks for it
    striker, keeper = make_agent("feint"), make_agent("strategic")
    config = config_for(striker, keeper, trial_config_for(MatchCreate(**QUICK)))
    assert config.keeper_sensing.full_visibility and not config.striker_sensing.full_visibility
    local = list(iter_set(striker, keeper, trials, seed, config))
    want = [p.result.to_json() for p in local]
    assert s_res.results == want and k_res.results == want
    assert s_res.recorded == [0, 1, 2]
    # the stored traces equal the in-process ones row for row, annotations included
    for p in local:
        got = httpx.get(f"{live.http}/api/matches/{m['id']}/trials/{p.result.index}/trace").json()
        assert got["trace"] == _roundtrip(p.trace.to_json())
        assert got["trace"]["annotations"], "the strategic keeper annotates every tick"
    info = httpx.get(f"{live.http}/api/matches/{m['id']}").json()
    assert info["status"] == "ended" and info["end_reason"] == "set complete"
    assert info["misses"] == {"striker": 0, "keeper": 0}


def test_in_process_lockstep_match_and_records(live: LiveServer) -> None:
    # A pause before each trial (intermission) so the spectator is in before the first one
    m = live.create(
        trials=2,
        clock="lockstep",
        seed=3,
        striker={"kind": "agent", "agent": "corner"},
        keeper={"kind": "agent", "agent": "hag"},
        intermission_s=1.0,
        **QUICK,
    )

    async def watch() -> list[dict[str, Any]]:
        async with ws_connect(live.ws(m["id"])) as ws:
            await send(ws, type="join", role="spectator")
            _, seen = await recv_until(ws, lambda x: x.get("kind") == "match_end", 30)
            return seen

    seen = asyncio.run(watch())
    config = trial_config_for(MatchCreate(**QUICK))
    want = [
        p.result.to_json() for p in iter_set(make_agent("corner"), make_agent("hag"), 2, 3, config)
    ]
    assert asyncio.run(_wait_ended(live, m["id"]))
    trials = httpx.get(f"{live.http}/api/matches/{m['id']}/trials").json()
    assert [{k: t[k] for k in want[0]} for t in trials] == want
    # the spectator saw every trial recorded, as the records hold them
    assert [e["detail"]["result"] for e in seen if e.get("kind") == "trial_recorded"] == want


async def _wait_ended(live: LiveServer, match_id: str, timeout: float = 30.0) -> bool:
    async with httpx.AsyncClient() as c:
        for _ in range(int(timeout / 0.05)):
            info = (await c.get(f"{live.http}/api/matches/{match_id}")).json()
            if info["status"] == "ended":
                return True
            await asyncio.sleep(0.05)
    return False


def test_realtime_remote_agent_with_spectator(live: LiveServer) -> None:
    """Realtime: a remote corner striker against the in-process HAG, watched by a spectator."""
    m = live.create(
        trials=1,
        clock="realtime",
        seed=1,
        intermission_s=0.0,
        striker={"kind": "remote_agent", "agent": "corner"},
        keeper={"kind": "agent", "agent": "hag"},
        **QUICK,
    )
    url = live.ws(m["id"])

    async def run() -> tuple[Any, list[dict[str, Any]]]:
        async with ws_connect(url) as spec:
            await send(spec, type="join", role="spectator")
            welcome = await recv_json(spec)
            assert welcome["role"] == "spectator" and welcome["seeds"]["agent_seed"] is None
            assert welcome["geometry"]["goal_line_x"] == 4.5
            assert welcome["match"]["status"] == "waiting"
            seat = RemoteSeat(
                make_agent("corner"), url, Role.STRIKER, m["seats"]["striker"]["token"]
            )
            task = asyncio.create_task(seat.run())
            _, seen = await recv_until(spec, lambda x: x.get("kind") == "match_end", 30)
            return await task, seen

    result, seen = asyncio.run(run())
    states = [x for x in seen if x["type"] == "state"]
    kinds = [x["kind"] for x in seen if x["type"] == "event"]
    assert kinds[0] == "seat_joined" and "trial_start" in kinds and "outcome" in kinds
    assert kinds.index("outcome") < kinds.index("trial_recorded") < kinds.index("set_end")
    ticks = [s["tick"] for s in states]
    assert ticks == sorted(ticks) and len(ticks) > 50  # a few seconds of play at 50 Hz
    assert any(s["state"]["kicked"] for s in states)
    assert result.end_reason == "set complete" and len(result.results) == 1
    trials = httpx.get(f"{live.http}/api/matches/{m['id']}/trials").json()
    assert trials[0]["outcome"] == result.results[0]["outcome"]
    trace = httpx.get(f"{live.http}/api/matches/{m['id']}/trials/0/trace").json()["trace"]
    assert len(trace["rows"]) == trials[0]["duration_s"] / TrialConfig().control_dt
    # the spectator saw the striker's actions as they were applied and stored
    col = trace["columns"].index("striker_action_dx")
    stored = {r[0]: r[col] for r in trace["rows"]}
    for s in states[1:]:
        assert s["actions"]["striker"]["dx"] == stored[s["tick"] - 1]


def test_human_seat_demonstration_and_patch(live: LiveServer) -> None:
    """A human striker's trial is a demonstration; PATCH changes its success annotation."""
    m = live.create(
        trials=1,
        clock="lockstep",
        seed=2,
        time_limit_s=0.5,
        striker={"kind": "human"},
        keeper={"kind": "agent", "agent": "hag"},
        study={"participant": "P01", "schedule": ["warm-up"]},
    )

    async def play() -> None:
        async with ws_connect(live.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=m["seats"]["striker"]["token"])
            seq = 0
            while True:
                msg = await recv_json(ws)
                if msg["type"] == "observation":
                    seq += 1
                    await send(ws, type="input", seq=seq, tick=msg["tick"], action={"dx": 1.0})
                if msg.get("kind") == "match_end":
                    return

    asyncio.run(asyncio.wait_for(play(), 20))
    trial = httpx.get(f"{live.http}/api/matches/{m['id']}/trials").json()[0]
    assert trial["outcome"] == "timeout" and trial["human_roles"] == ["striker"]
    assert trial["successful"] == {"striker": False}  # a striker succeeds with a goal only
    demos = httpx.get(f"{live.http}/api/demonstrations", params={"participant": "P01"}).json()
    assert [(d["match_id"], d["source"], d["successful"]) for d in demos] == [
        (m["id"], "outcome", False)
    ]
    r = httpx.patch(
        f"{live.http}/api/matches/{m['id']}/trials/0/annotation", json={"successful": True}
    )
    assert r.status_code == 200 and r.json()["successful"] == {"striker": True}
    demos = httpx.get(f"{live.http}/api/demonstrations", params={"participant": "P01"}).json()
    assert [(d["source"], d["successful"]) for d in demos] == [("manual", True)]
    bad = httpx.patch(
        f"{live.http}/api/matches/{m['id']}/trials/0/annotation",
        json={"successful": True, "role": "keeper"},
    )
    assert bad.status_code == 404
    lines = httpx.get(f"{live.http}/api/matches/{m['id']}/export").text.splitlines()
    kinds = [json.loads(x)["kind"] for x in lines]
    assert kinds[:2] == ["match", "trial"] and "event" in kinds
    first = json.loads(lines[0])
    assert first["study"]["participant"] == "P01" and first["match"]["has_study"]
    tr = json.loads(lines[1])["trace"]
    col = tr["columns"].index("striker_action_dx")
    assert {r[col] for r in tr["rows"]} == {1.0}


def test_rest_errors(live: LiveServer) -> None:
    url = f"{live.http}/api/matches"
    bad_agent = httpx.post(url, json={"keeper": {"kind": "agent", "agent": "nobody"}})
    assert bad_agent.status_code == 422 and "unknown agent" in bad_agent.json()["detail"]
    wrong_role = httpx.post(url, json={"keeper": {"kind": "agent", "agent": "feint"}})
    assert wrong_role.status_code == 422 and "cannot play keeper" in wrong_role.json()["detail"]
    assert httpx.post(url, json={"trials": 0}).status_code == 422
    assert httpx.post(url, json={"time_limit_s": "NaN"}).status_code == 422
    assert httpx.get(f"{url}/m_nothing").status_code == 404
    m = live.create(striker={"kind": "human"}, keeper={"kind": "agent", "agent": "hag"})
    claim = httpx.post(f"{url}/{m['id']}/seats/striker")
    # a claim mints a new token: the creator's is never handed on
    assert claim.status_code == 200 and claim.json()["token"] != m["seats"]["striker"]["token"]
    assert httpx.post(f"{url}/{m['id']}/seats/striker").status_code == 409
    assert httpx.post(f"{url}/{m['id']}/seats/keeper").status_code == 400
    ended = httpx.post(f"{url}/{m['id']}/end")
    assert ended.status_code == 200 and ended.json()["end_reason"] == "ended by admin"
    assert httpx.get(f"{url}/{m['id']}").json()["status"] == "ended"


def test_seeds_in_welcome(live: LiveServer) -> None:
    m = live.create(
        clock="lockstep",
        seed=11,
        striker={"kind": "remote_agent"},
        keeper={"kind": "agent", "agent": "hag"},
    )

    async def join() -> dict[str, Any]:
        async with ws_connect(live.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=m["seats"]["striker"]["token"])
            return await recv_json(ws)

    w = asyncio.run(join())
    assert w["seeds"]["agent_seed"] == agent_seed(11, Role.STRIKER)
    assert w["seeds"]["agent_seeds"]["keeper"] == agent_seed(11, Role.KEEPER)
    assert w["resumed"] is False and w["snapshot"]["last_seq"] is None
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")


def test_sensing_exact_for_an_agent_that_asks_and_explicit_settings_kept() -> None:
    """The strategic keeper declares exact sensing (seat_needs); its seat senses exactly."""
    for kind in ("agent", "remote_agent"):
        spec = MatchCreate(
            striker={"kind": "remote_agent", "agent": "feint"},  # type: ignore[arg-type]
            keeper={"kind": kind, "agent": "strategic"},  # type: ignore[arg-type]
            sensing={"opponent_delay_s": 0.3},  # type: ignore[arg-type]
        )
        cfg = trial_config_for(spec)
        assert cfg.keeper_sensing.full_visibility, kind
        assert (
            not cfg.striker_sensing.full_visibility and cfg.striker_sensing.opponent_delay_s == 0.3
        )
    # equal to the in-process runner's config for the same pairing and base config
    base = trial_config_for(MatchCreate())
    spec = MatchCreate(keeper={"kind": "agent", "agent": "strategic"})  # type: ignore[arg-type]
    runner = config_for(make_agent("feint"), make_agent("strategic"), base)
    assert (
        trial_config_for(spec).keeper_sensing.full_visibility
        == runner.keeper_sensing.full_visibility
    )
    # a HAG keeper, a human keeper and an unknown remote label keep the match's sensing
    for seat in (
        {"kind": "agent", "agent": "hag"},
        {"kind": "human"},
        {"kind": "remote_agent", "agent": "no-such-bot"},
    ):
        cfg = trial_config_for(MatchCreate(keeper=seat))  # type: ignore[arg-type]
        assert not cfg.keeper_sensing.full_visibility, seat
    # an explicit full_visibility still applies to both robots
    cfg = trial_config_for(MatchCreate(sensing={"full_visibility": True}))  # type: ignore[arg-type]
    assert cfg.keeper_sensing.full_visibility and cfg.striker_sensing.full_visibility
