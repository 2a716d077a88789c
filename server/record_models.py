"""The records' rows as the API's models: what ``server/api.py`` and the lobby answer.

``server.records`` owns the SQL and returns rows; this module reads them into the
wire's pydantic models (``arena_core.protocol``): a trial's result, its record with the
demonstration marks, a stored match's ``MatchInfo``, the demonstrations.
"""

from __future__ import annotations

import json
import sqlite3
from typing import TYPE_CHECKING

from arena_core.protocol import (
    Demonstration,
    MatchCreate,
    MatchInfo,
    MatchStatus,
    SeatInfo,
    SeatKind,
    SensingSpec,
    TemplatesRef,
    TrialRecord,
    TrialResultMsg,
)
from server.records import Records

if TYPE_CHECKING:
    from server.hub import MatchHub


def result_of(row: sqlite3.Row) -> TrialResultMsg:
    """A trial row's result, as the wire says it."""
    return TrialResultMsg(
        index=row["idx"],
        seed=row["seed"],
        outcome=row["outcome"],
        duration_s=row["duration_s"],
        kick_time_s=row["kick_time_s"],
        final_d_star_m=row["final_d_star_m"],
    )


def templates_of(row: sqlite3.Row) -> dict[str, TemplatesRef]:
    """The match row's ``templates_json``: the templates of its in-process BIS seats."""
    text = row["templates_json"]
    if text is None:
        return {}
    return {role: TemplatesRef.model_validate(ref) for role, ref in json.loads(text).items()}


def trial_records(records: Records, match_id: str) -> list[TrialRecord]:
    """The recorded trials of ``match_id``, with which human seats were marked successful."""
    demos: dict[int, dict[str, bool]] = {}
    for d in records.demonstration_rows(match_id):
        demos.setdefault(d["trial"], {})[d["role"]] = bool(d["successful"])
    out = []
    for r in records.trial_rows(match_id):
        humans = [
            role for role in ("striker", "keeper") if r[f"{role}_kind"] == SeatKind.HUMAN.value
        ]
        out.append(
            TrialRecord(
                match_id=match_id,
                index=r["idx"],
                seed=r["seed"],
                outcome=r["outcome"],
                duration_s=r["duration_s"],
                kick_time_s=r["kick_time_s"],
                final_d_star_m=r["final_d_star_m"],
                misses={"striker": r["striker_misses"], "keeper": r["keeper_misses"]},
                human_roles=humans,  # type: ignore[arg-type]
                successful=demos.get(r["idx"], {}),  # type: ignore[arg-type]
                recorded_at=r["recorded_at"],
                templates=templates_of(r),  # type: ignore[arg-type]
                seat_held=None if r["seat_held"] is None else bool(r["seat_held"]),
            )
        )
    return out


def info_from_row(hub: MatchHub, row: sqlite3.Row) -> MatchInfo:
    """A match of the records (ended, or of an earlier run) as ``GET /api/matches`` says it."""
    spec = MatchCreate.model_validate_json(row["config_json"])
    cfg = json.loads(row["trial_config_json"])
    trials = hub.records.trial_rows(row["id"])
    refs = templates_of(row)

    def seat(role: str) -> SeatInfo:
        return SeatInfo(
            kind=row[f"{role}_kind"],
            agent=row[f"{role}_agent"],
            claimed=False,
            connected=False,
            templates=refs.get(role),
        )

    return MatchInfo(
        id=row["id"],
        label=row["label"],
        # 'interrupted' (records.py: running when the server stopped) is over for a client
        status=MatchStatus.ENDED if row["status"] == "interrupted" else MatchStatus(row["status"]),
        clock=spec.clock,
        trials=spec.trials,
        seed=spec.seed,
        time_limit_s=spec.time_limit_s,
        control_dt=cfg["control_dt"],
        sensing=SensingSpec.model_validate(spec.sensing.model_dump()),
        seats={"striker": seat("striker"), "keeper": seat("keeper")},
        trial=len(trials),
        results=[result_of(t) for t in trials],
        lockstep_deadline_s=spec.lockstep_deadline_s,
        intermission_s=spec.intermission_s if spec.intermission_s is not None else 0.0,
        hold_s=hub.settings.hold_s,
        grace_s=hub.settings.grace_s,
        created_at=row["created_at"],
        ended_at=row["ended_at"],
        end_reason=row["end_reason"],
        misses={
            "striker": sum(t["striker_misses"] for t in trials),
            "keeper": sum(t["keeper_misses"] for t in trials),
        },
        has_study=row["study_json"] is not None,
        ws_path=f"/ws/matches/{row['id']}",
    )


def demonstrations_of(
    records: Records,
    participant: str | None = None,
    successful: bool | None = None,
    role: str | None = None,
) -> list[Demonstration]:
    """The stored demonstrations, those of ``participant``, ``successful`` or ``role`` if given."""
    out = []
    for d in records.demonstration_rows():
        if participant is not None and d["participant"] != participant:
            continue
        if successful is not None and bool(d["successful"]) != successful:
            continue
        if role is not None and d["role"] != role:
            continue
        out.append(
            Demonstration(
                match_id=d["match_id"],
                trial=d["trial"],
                role=d["role"],
                outcome=d["outcome"],
                successful=bool(d["successful"]),
                source=d["source"],
                participant=d["participant"],
                trace_url=f"/api/matches/{d['match_id']}/trials/{d['trial']}/trace",
            )
        )
    return out
