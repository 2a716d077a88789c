"""A study block resumed in a new match goes on as if it had not been interrupted.

A block is one set for its opponent agent: BIS learns online over the block's trials
(figure 7 splits a run of 25 into blocks of 5). When the block is resumed in a new match
(a restart of the server, a trial not held, an abandoned match: docs/study.md), that
match plays on from the block's next trial:

- **The seeds**: every match of the block plays the block's own set seed
  (``study_sessions.block_seed``), and its trial ``i`` is the block's trial
  ``first_trial + i``, played with ``trial_seed(seed, first_trial + i)``
  (``MatchRules.first_trial``): the trials of the uninterrupted block. The agent's
  seed (``agent_seed`` of the set seed) is the block's too.
- **The agent's state**: after its reset, the agent is given the block's earlier stored
  trials as it saw them (``MatchRules.history``, played back by ``replay``): for each
  trial ``start_trial``, then per tick the observation the trace recorded for its seat
  (``act`` and ``annotation``, whose answers are dropped), then ``end_trial`` with the
  stored outcome. An agent whose decisions depend only on its observations and its own
  generator (BIS, HAG, the human models) ends up with the beliefs and the random state
  of the block played through. The trial that was in play when the block stopped was
  never stored; it is played again, as in the uninterrupted block, from its start.

The observations come from the stored trace (``arena_core/trace.py``): its
``<role>_obs_*`` columns are the noisy poses, ball and ball velocity the seat's agent got
(bit for bit: float64); ``kicked`` is true from the tick after the ``ball_struck`` event,
the striker's ``opponent_dived`` from the tick after the ``dive`` event, and
``opponent_delay_s`` is the seat's sensing delay (``Sensor.delay_s``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from agents.base import Agent
from arena_core.packed_trace import unpack_trace
from arena_core.sensing import Sensor
from arena_core.types import Observation, Outcome, Pose, Role, TrialConfig, Vec2

# One earlier trial as a seat's agent saw it: its observations in tick order, its outcome.
SeenTrial = tuple[list[Observation], Outcome]


def delay_s(config: TrialConfig, role: Role) -> float:
    """The ``opponent_delay_s`` of ``role``'s observations in a match of ``config``."""
    cfg = config.striker_sensing if role is Role.STRIKER else config.keeper_sensing
    return Sensor(cfg, config.control_dt, np.random.default_rng(0)).delay_s


def _after(events: Iterable[Mapping[str, Any]], kind: str) -> float:
    """The tick of the first ``kind`` event (the observations after it show it), or inf."""
    return min((int(e["tick"]) for e in events if e["kind"] == kind), default=float("inf"))


def observations(trace: Mapping[str, Any], role: Role, delay: float) -> list[Observation]:
    """The observations ``role``'s agent acted on, one per row of an unpacked trace."""
    col = {c: i for i, c in enumerate(trace["columns"])}
    p = f"{role.value}_obs_"
    own = [col[p + c] for c in ("own_x", "own_y", "own_theta")]
    opp = [col[p + c] for c in ("opp_x", "opp_y", "opp_theta")]
    ball = [col[p + c] for c in ("ball_x", "ball_y")]
    vel = [col[p + c] for c in ("ball_vx", "ball_vy")]
    kicked = _after(trace["events"], "ball_struck")
    dived = _after(trace["events"], "dive") if role is Role.STRIKER else float("inf")
    it, itt = col["tick"], col["t"]
    out = []
    for r in trace["rows"]:
        tick = int(r[it])
        out.append(
            Observation(
                tick,
                float(r[itt]),
                Pose(*(float(r[i]) for i in own)),
                Pose(*(float(r[i]) for i in opp)),
                Vec2(*(float(r[i]) for i in ball)),
                Vec2(*(float(r[i]) for i in vel)),
                tick > kicked,
                tick > dived,
                delay,
            )
        )
    return out


def block_history(
    rows: Iterable[Any], block: int, before: int, role: Role, delay: float
) -> list[SeenTrial]:
    """The stored trials of a session's ``block`` before block trial ``before``, one per
    block trial (a trial not held was played again: the row that counts is the held one),
    as ``role``'s agent saw them. ``rows``: ``Records.session_trial_rows``. A block trial
    missing, or stored without its trace, raises ValueError (the state cannot be rebuilt)."""
    held: dict[int, Any] = {}
    for r in rows:
        if r["study_block"] != block or r["block_trial"] >= before:
            continue
        if r["seat_held"] == 0:
            continue
        held[int(r["block_trial"])] = r
    out: list[SeenTrial] = []
    for k in range(before):
        r = held.get(k)
        if r is None or r["trace_gz"] is None:
            raise ValueError(f"block trial {k + 1} is not stored with its trace")
        trace = unpack_trace(r["trace_gz"])
        out.append((observations(trace, role, delay), Outcome(r["outcome"])))
    return out


def replay(agent: Agent, trials: Sequence[SeenTrial], first: int = 0) -> None:
    """Play ``trials`` back into ``agent`` (just reset), as block trials ``first``, ..."""
    for i, (seen, outcome) in enumerate(trials):
        agent.start_trial(first + i)
        for obs in seen:
            agent.act(obs)
            agent.annotation()
        agent.end_trial(outcome)
