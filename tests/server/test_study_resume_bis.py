"""A study block resumed after trial k goes on as the block not interrupted (issue 22).

BIS learns online over a block (figure 7). A block resumed in a new match (a restart) plays
the block's own trial seeds and gives the opponent the block's earlier stored trials after
its reset (server/study_resume.py); these tests play a block through and the same block
stopped after trial k, its first k trials stored as the server stores them (packed traces),
and compare what BIS does next and what it has learned.
"""

from __future__ import annotations

import asyncio
import json
import math
import sqlite3
from dataclasses import replace
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from websockets.asyncio.client import connect

from agents.base import Agent
from agents.registry import make_agent
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.packed_trace import pack_trace, unpack_trace
from arena_core.rollout import PlayedTrial, agent_seed, iter_set, play_trial, trial_seed
from arena_core.types import Observation, Role, TrialConfig
from server.study_resume import block_history, delay_s, observations, replay
from tests.server.conftest import TEST_SETTINGS, LiveServer, start_server
from tests.web.study_protocols import write_protocol

SEED = 20130506
TRIALS, K = 4, 2  # a block of 4, stopped after its 2nd trial


class Seen(Agent):
    """Wraps an agent and keeps every observation it is given (what it saw, per trial)."""

    def __init__(self, inner: Agent) -> None:
        super().__init__()
        self.inner, self.roles, self.seat_needs = inner, inner.roles, inner.seat_needs
        self.seen: list[list[Observation]] = []

    def reset(self, geometry, role, seed):  # type: ignore[no-untyped-def]
        self.inner.reset(geometry, role, seed)

    def start_trial(self, index: int) -> None:
        self.seen.append([])
        self.inner.start_trial(index)

    def act(self, obs):  # type: ignore[no-untyped-def]
        self.seen[-1].append(obs)
        return self.inner.act(obs)

    def end_trial(self, outcome):  # type: ignore[no-untyped-def]
        self.inner.end_trial(outcome)

    def annotation(self):  # type: ignore[no-untyped-def]
        return self.inner.annotation()


def keeper() -> Agent:
    return make_agent("human-keeper:3", Role.KEEPER)


def stored(played: list[PlayedTrial]) -> list[dict[str, object]]:
    """The trials as ``Records.session_trial_rows`` gives them (block 0, packed traces)."""
    return [
        {
            "study_block": 0,
            "block_trial": i,
            "seat_held": 1,
            "outcome": p.result.outcome.value,
            "trace_gz": pack_trace(p.trace),
        }
        for i, p in enumerate(played)
    ]


def plain(v: object) -> object:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    return v if isinstance(v, (bool, int, float, str, type(None))) else type(v).__name__


def learned(bis: Agent) -> dict[str, object]:
    """What BIS carries from trial to trial: its generator and every number and array of
    its model (the beliefs: responses, reachability, durations, dive, reaction)."""
    model = vars(bis.model)  # type: ignore[attr-defined]
    state = {k: plain(v) for k, v in sorted(model.items())}
    return {"rng": bis.rng.bit_generator.state, **state}


@pytest.fixture(scope="module")
def through() -> tuple[list[PlayedTrial], list[dict[str, object]]]:
    """The block played through: its trials, and BIS's learned state after each."""
    bis = make_agent("bis", Role.STRIKER)
    out, states = [], []
    for p in iter_set(bis, keeper(), TRIALS, SEED):
        out.append(p)
        states.append(learned(bis))
    return out, states


def test_the_observations_are_rebuilt_bit_for_bit_from_the_stored_trace() -> None:
    striker, kp = Seen(make_agent("bis", Role.STRIKER)), Seen(keeper())
    played = list(iter_set(striker, kp, 2, SEED))
    config = TrialConfig()
    for role, who in ((Role.STRIKER, striker), (Role.KEEPER, kp)):
        for p, seen in zip(played, who.seen, strict=True):
            trace = unpack_trace(pack_trace(p.trace))
            assert observations(trace, role, delay_s(config, role)) == seen
    # The trials had a kick (kicked turns true) and the striker's seen dive is rebuilt too.
    assert any(o.kicked for o in striker.seen[0]) and not striker.seen[0][0].kicked
    assert delay_s(config, Role.STRIKER) == pytest.approx(TrialConfig().control_dt * round(
        TrialConfig().striker_sensing.opponent_delay_s / TrialConfig().control_dt
    ))  # fmt: skip


def test_a_resumed_block_gives_bis_the_beliefs_and_decisions_of_the_block_played_through(
    through: tuple[list[PlayedTrial], list[dict[str, object]]],
) -> None:
    played, states = through
    config = TrialConfig()
    history = block_history(stored(played), 0, K, Role.STRIKER, delay_s(config, Role.STRIKER))
    assert [len(h[0]) for h in history] == [p.trace.ticks for p in played[:K]]
    # The new match: BIS reset with the block's agent seed, then the stored trials.
    bis, kp = make_agent("bis", Role.STRIKER), keeper()
    bis.reset(DEFAULT_GEOMETRY, Role.STRIKER, agent_seed(SEED, Role.STRIKER))
    replay(bis, history)
    assert learned(bis) == states[K - 1]
    # The keeper stands for the person (whose play is theirs): its state is rebuilt the same way.
    kp.reset(DEFAULT_GEOMETRY, Role.KEEPER, agent_seed(SEED, Role.KEEPER))
    replay(kp, block_history(stored(played), 0, K, Role.KEEPER, delay_s(config, Role.KEEPER)))
    for i in range(K, TRIALS):  # the rest of the block, its trial i with the block's seed
        again = play_trial(bis, kp, trial_seed(SEED, i), i, config)
        assert again.result == played[i].result
        assert again.trace.flat == played[i].trace.flat  # every decision the same
        assert learned(bis) == states[i]


def test_without_the_history_bis_starts_afresh_and_decides_otherwise(
    through: tuple[list[PlayedTrial], list[dict[str, object]]],
) -> None:
    """The check above can fail: a fresh BIS (what a resumed block had before) differs."""
    played, states = through
    bis, kp = make_agent("bis", Role.STRIKER), keeper()
    bis.reset(DEFAULT_GEOMETRY, Role.STRIKER, agent_seed(SEED, Role.STRIKER))
    kp.reset(DEFAULT_GEOMETRY, Role.KEEPER, agent_seed(SEED, Role.KEEPER))
    assert learned(bis) != states[K - 1]
    again = play_trial(bis, kp, trial_seed(SEED, K), K, TrialConfig())
    assert again.trace.flat != played[K].trace.flat


def test_the_history_takes_the_held_row_of_each_block_trial_and_refuses_a_gap(
    through: tuple[list[PlayedTrial], list[dict[str, object]]],
) -> None:
    played, _ = through
    rows = stored(played)
    not_held = dict(rows[1], seat_held=0, outcome="timeout", trace_gz=pack_trace(played[0].trace))
    other_block = dict(rows[0], study_block=1)
    d = delay_s(TrialConfig(), Role.STRIKER)
    got = block_history([rows[0], not_held, rows[1], other_block], 0, 2, Role.STRIKER, d)
    want = block_history(rows[:2], 0, 2, Role.STRIKER, d)
    assert got == want and [o.value for _, o in got] == [p.result.outcome.value for p in played[:2]]
    with pytest.raises(ValueError, match="block trial 2 is not stored"):
        block_history([rows[0], not_held], 0, 2, Role.STRIKER, d)
    with pytest.raises(ValueError, match="block trial 1 is not stored with its trace"):
        block_history([dict(rows[0], trace_gz=None)], 0, 1, Role.STRIKER, d)
    assert math.isfinite(d) and np.isfinite(d)


KEEPER_STUDY = """
[study]
name = "resume-bis"
participant_codes = "K[0-9]{2}"
intermission_s = 0.2

[[condition]]
name = "k"
role = "keeper"
opponent = "bis"
time_limit_s = 5

[[condition.block]]
name = "run"
trials = 2
"""


def test_a_block_resumed_after_a_restart_plays_on_as_the_block_played_through(
    tmp_path: Path,
) -> None:
    """End to end on a real server: the keeper's seat joined and held still (no input, so the
    trials depend on the seeds and BIS alone). One database plays the block through; another
    stops the server during its second trial and serves the file again: its second trial is
    bit for bit the first database's (seed, outcome, every tick, BIS's annotations)."""
    study = write_protocol(tmp_path, KEEPER_STUDY)
    settings = replace(TEST_SETTINGS, study_file=study)

    def post(s: LiveServer, path: str) -> dict[str, Any]:
        body = {"participant": "K01"} if path == "/sessions" else None
        r = httpx.post(f"{s.http}/api/study{path}", json=body, timeout=10)
        assert r.status_code == 200, r.text
        out: dict[str, Any] = r.json()
        return out

    def keep(s: LiveServer, seat: dict[str, Any], outcomes: int | None) -> None:
        """Hold the seat until the match ends, or until ``outcomes`` trials have ended and
        the next one has started."""

        async def run() -> None:
            async with connect(s.http.replace("http", "ws") + seat["ws_path"]) as ws:
                join = {"type": "join", "role": "keeper", "token": seat["token"]}
                await ws.send(json.dumps(join))
                seen = 0
                while True:
                    m = json.loads(await asyncio.wait_for(ws.recv(), 30))
                    kind = m.get("kind")
                    seen += kind == "outcome"
                    if kind == "match_end" or (kind == "trial_start" and seen == outcomes):
                        return

        asyncio.run(run())

    def block_trials(db: Path) -> list[tuple[Any, ...]]:
        conn = sqlite3.connect(db)
        try:
            return conn.execute(
                "SELECT m.study_first_trial + t.idx, m.seed, t.seed, t.outcome, t.trace_gz"
                " FROM trials t JOIN matches m ON m.id = t.match_id ORDER BY 1"
            ).fetchall()
        finally:
            conn.close()

    through = start_server(tmp_path / "through.sqlite3", settings)
    try:
        sid = post(through, "/sessions")["id"]
        post(through, f"/sessions/{sid}/consent")
        keep(through, post(through, f"/sessions/{sid}/next"), None)
    finally:
        through.stop()

    db = tmp_path / "resumed.sqlite3"
    s = start_server(db, settings)
    try:
        sid = post(s, "/sessions")["id"]
        post(s, f"/sessions/{sid}/consent")
        first = post(s, f"/sessions/{sid}/next")
        keep(s, first, 1)  # the first trial stored, the second begun: the server stops
    finally:
        s.stop()
    s = start_server(db, settings)
    try:
        seat = post(s, f"/sessions/{sid}/next")
        assert seat["first_trial"] == 1 and seat["match_id"] != first["match_id"]
        rules = s.hub.get(seat["match_id"]).rules  # type: ignore[union-attr]
        assert rules.first_trial == 1 and len(rules.history[Role.STRIKER]) == 1
        keep(s, seat, None)
    finally:
        s.stop()

    a, b = block_trials(tmp_path / "through.sqlite3"), block_trials(db)
    assert [r[0] for r in a] == [r[0] for r in b] == [0, 1]
    assert a[0][1] == b[0][1] == b[1][1]  # every match of the block: the block's set seed
    assert a[1][2] == b[1][2] == trial_seed(a[0][1], 1)
    ta, tb = unpack_trace(a[1][4]), unpack_trace(b[1][4])
    assert a[1][3] == b[1][3] and ta["rows"] == tb["rows"]
    assert ta["annotations"] == tb["annotations"] and len(ta["annotations"]) > 0
