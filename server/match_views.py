"""What a match looks like from outside: ``MatchInfo``, a joining client's ``Welcome`` and
``Snapshot``, the seeds. Pure functions of ``MatchRules``' state (no I/O, no clock)."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from arena_core.protocol import (
    MatchInfo,
    Seeds,
    SensingSpec,
    Snapshot,
    TrialResultMsg,
    Welcome,
    encode,
)
from arena_core.rollout import agent_seed
from arena_core.trial import PenaltyTrial
from arena_core.types import Role, TrialResult
from server import encoding

if TYPE_CHECKING:
    from server.match_rules import MatchRules

ROLES = (Role.STRIKER, Role.KEEPER)


def result_msg(r: TrialResult) -> TrialResultMsg:
    return TrialResultMsg.model_validate(r.to_json())


def agent_seeds(set_seed: int) -> dict[str, int]:
    return {r.value: agent_seed(set_seed, r) for r in ROLES}


def seeds(m: MatchRules, role: Role | None) -> Seeds:
    by_role = agent_seeds(m.spec.seed)
    return Seeds(
        set_seed=m.spec.seed,
        agent_seed=None if role is None else by_role[role.value],
        agent_seeds=by_role,  # type: ignore[arg-type]
    )


def time_left(m: MatchRules, trial: PenaltyTrial) -> float:
    return max(0.0, m.config.time_limit_s - trial.t)


def config_dict(m: MatchRules) -> dict[str, object]:
    return dataclasses.asdict(m.config)


def info(m: MatchRules, with_tokens: bool = False) -> MatchInfo:
    return MatchInfo(
        id=m.id,
        label=m.spec.label,
        status=m.status,
        clock=m.spec.clock,
        trials=m.spec.trials,
        seed=m.spec.seed,
        time_limit_s=m.config.time_limit_s,
        control_dt=m.config.control_dt,
        sensing=SensingSpec.model_validate(m.spec.sensing.model_dump()),
        seats={r.value: m.seats[r].info(with_tokens) for r in ROLES},
        trial=m.trial_index,
        results=[result_msg(r) for r in m.results],
        lockstep_deadline_s=m.spec.lockstep_deadline_s,
        intermission_s=m.intermission_s,
        hold_s=m.settings.hold_s,
        grace_s=m.settings.grace_s,
        created_at=m.created_at,
        ended_at=m.ended_at,
        end_reason=m.end_reason if m.ended else None,
        misses={r.value: m.seats[r].total_misses for r in ROLES},
        has_study=m.spec.study is not None,
        ws_path=f"/ws/matches/{m.id}",
        spectators=len(m.spectators),
        paused=m.paused,
    )


def snapshot(m: MatchRules, role: Role | None, with_state: bool) -> Snapshot:
    trial = m.trial
    in_trial = trial is not None and not trial.done
    obs = state = None
    if trial is not None and in_trial:
        left = time_left(m, trial)
        if role is not None:
            obs = encoding.observation_msg(trial.observation(role))
        if role is None or with_state:
            state = encoding.state_msg(trial.state())
    else:
        left = m.config.time_limit_s
    return Snapshot(
        status=m.status,
        trial=m.trial_index,
        in_trial=in_trial,
        tick=trial.tick if trial is not None else 0,
        t=trial.t if trial is not None else 0.0,
        time_left_s=left,
        results=[result_msg(r) for r in m.results],
        last_seq=None if role is None else m.seats[role].last_seq,
        observation=obs,
        state=state,
    )


def welcome_text(m: MatchRules, role: Role | None, resumed: bool, with_state: bool) -> str:
    """The encoded ``welcome`` of a client joining as ``role`` (None: a spectator)."""
    w = Welcome(
        role="spectator" if role is None else role.value,
        resumed=resumed,
        match=info(m),
        geometry=m.geometry.to_dict(),
        trial_config=config_dict(m),
        clock=m.spec.clock,
        control_dt=m.config.control_dt,
        seeds=seeds(m, role),
        snapshot=snapshot(m, role, with_state),
    )
    return encode(w)
