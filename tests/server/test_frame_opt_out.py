"""A player that joins with ``observations: false`` gets the state frames only.

A browser page draws and answers from the state frames, so it asks the server for no
observation frames (one frame a tick, not two). Agents and teleop keep the default and
get both. Through a real server on loopback.
"""

from __future__ import annotations

import asyncio
from typing import Any

import httpx

from arena_core.protocol import ErrorMsg, Join, parse_client_message
from tests.server.conftest import LiveServer, recv_json, send, ws_connect


def _two_human_match(live: LiveServer) -> dict[str, Any]:
    return live.create(
        clock="realtime",
        trials=1,
        time_limit_s=30.0,
        intermission_s=0.0,
        striker={"kind": "human"},
        keeper={"kind": "human"},
    )


def test_join_parses_the_opt_out_and_refuses_a_player_with_no_frames() -> None:
    join = parse_client_message(
        '{"type":"join","role":"striker","token":"t","with_state":true,"observations":false}'
    )
    assert isinstance(join, Join) and not join.observations and join.with_state
    default = parse_client_message('{"type":"join","role":"keeper","token":"t"}')
    assert isinstance(default, Join) and default.observations  # agents, teleop: unchanged
    bad = parse_client_message('{"type":"join","role":"striker","token":"t","observations":false}')
    assert isinstance(bad, ErrorMsg) and bad.ref == "join"
    assert "observations=false needs with_state=true" in bad.message
    # a spectator gets state frames only anyway: the field changes nothing for it
    spectator = parse_client_message('{"type":"join","role":"spectator","observations":false}')
    assert isinstance(spectator, Join)


def test_opted_out_player_gets_state_frames_only_and_still_plays(live: LiveServer) -> None:
    """The striker opts out and answers each state frame; the keeper keeps the default."""
    m = _two_human_match(live)
    tokens = {r: m["seats"][r]["token"] for r in ("striker", "keeper")}

    async def go() -> tuple[dict[str, int], dict[str, int], list[tuple[float, float]], list[str]]:
        striker = await ws_connect(live.ws(m["id"]))
        keeper = await ws_connect(live.ws(m["id"]))
        await send(keeper, type="join", role="keeper", token=tokens["keeper"], with_state=True)
        await send(
            striker,
            type="join",
            role="striker",
            token=tokens["striker"],
            with_state=True,
            observations=False,
        )
        got: dict[str, dict[str, int]] = {"striker": {}, "keeper": {}}
        xs: list[tuple[float, float]] = []
        errors: list[str] = []

        async def read(role: str, ws: Any) -> None:
            seq = 0
            while got[role].get("state", 0) < 60:
                x = await recv_json(ws)
                got[role][x["type"]] = got[role].get(x["type"], 0) + 1
                if x["type"] == "error":
                    errors.append(x["message"])
                if role == "striker" and x["type"] == "state":
                    pose = x["state"]["striker"]
                    xs.append((pose["x"], pose["y"]))
                    seq += 1  # the page's way: one input in answer to each state frame
                    action = {"dx": 1.0, "dy": 0.0, "dtheta": 0.0}
                    await send(ws, type="input", seq=seq, tick=x["tick"], action=action)

        await asyncio.gather(read("striker", striker), read("keeper", keeper))
        await striker.close()
        await keeper.close()
        return got["striker"], got["keeper"], xs, errors

    striker, keeper, xs, errors = asyncio.run(asyncio.wait_for(go(), 30))
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")
    assert striker.get("welcome") == 1 and striker["state"] == 60
    assert "observation" not in striker, striker
    assert keeper["state"] == 60 and keeper.get("observation", 0) > 0, keeper  # the default
    assert not errors, errors
    # the inputs answering state frames drove the striker forward: it walked (over 60 ticks
    # its first and last positions are more than a centimetre apart; it stands still without)
    (x0, y0), (x1, y1) = xs[0], xs[-1]
    assert ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5 > 0.01, (xs[0], xs[-1])
