"""What counts as a participant's data trial, and the study's tidy tables.

One rule, in one place (issue 22's contract): a trial is a participant's data trial
iff its match has a participant and is not practice (``study_practice`` 0, or absent:
matches from before protocols had no practice), and its ``seat_held`` is not 0 (every
human seat was held by its participant for the whole trial; NULL on rows from before
the column). Trials of a match interrupted by a server stop never got a row. A
conceded trial is data: the striker did not score. Success is the striker's: ``goal``.

``DATA_TRIAL_SQL`` is that rule as a WHERE fragment over ``matches m`` and
``trials t``; ``is_data_trial`` is the same rule on one joined row. The exports, the
report (tournament/study_report.py) and the demonstrations all use them.

Everything here is a pure function of a ``sqlite3.Connection``: no server, no clock.
Columns that a file of an older schema lacks read as NULL. The columns are
documented in docs/study.md, "Records and exports".
"""

from __future__ import annotations

import csv
import io
import json
import sqlite3
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

# Needs the current schema (study_practice, seat_held); is_data_trial reads older files.
DATA_TRIAL_SQL = (
    "(m.participant IS NOT NULL AND COALESCE(m.study_practice, 0) = 0"
    " AND COALESCE(t.seat_held, 1) != 0)"
)

# Columns of matches / trials this module reads, with the table they come from. Those
# added by later schemas are read as NULL from a file that lacks them.
_MATCH_COLUMNS = (
    "id", "participant", "study_session", "study_condition", "study_block", "study_block_name",
    "study_first_trial", "study_block_trials", "study_practice", "protocol_digest",
    "striker_kind", "striker_agent", "keeper_kind", "keeper_agent", "templates_json",
    "status", "end_reason", "created_at",
)  # fmt: skip
_TRIAL_COLUMNS = (
    "idx", "seed", "outcome", "duration_s", "kick_time_s", "final_d_star_m", "seat_held",
    "recorded_at",
)  # fmt: skip

# The per-trial table, in order (docs/study.md documents each).
TRIAL_COLUMNS = (
    "participant", "session", "condition", "block", "block_name", "trial", "block_trials",
    "role", "opponent", "templates_sha256", "outcome", "success", "duration_s", "kick_time_s",
    "final_d_star_m", "seat_held", "practice", "data", "match_id", "match_trial", "seed",
    "protocol_digest", "match_status", "end_reason", "recorded_at",
)  # fmt: skip

PARTICIPANT_COLUMNS = (
    "participant", "condition", "role", "opponent", "data_trials", "goals", "success_rate",
    "conceded", "timeouts", "practice_trials", "excluded_trials", "blocks", "protocol_digest",
    "first_recorded_at", "last_recorded_at",
)  # fmt: skip


def _columns(conn: sqlite3.Connection, table: str) -> set[str]:
    return {r[1] for r in conn.execute(f"PRAGMA table_info({table})")}


def _select(conn: sqlite3.Connection, alias: str, table: str, cols: Sequence[str]) -> str:
    have = _columns(conn, table)
    return ", ".join(
        f"{alias}.{c} AS {alias}_{c}" if c in have else f"NULL AS {alias}_{c}" for c in cols
    )


def is_data_trial(row: Mapping[str, Any]) -> bool:
    """``DATA_TRIAL_SQL`` on one row with ``participant``, ``study_practice``, ``seat_held``."""
    return (
        row.get("participant") is not None
        and not row.get("study_practice")
        and row.get("seat_held") != 0
    )


def participant_role(striker_kind: str, keeper_kind: str) -> str | None:
    """The participant's seat: the human one (a striker when both are, as the study page)."""
    if striker_kind == "human":
        return "striker"
    if keeper_kind == "human":
        return "keeper"
    return None


def _templates_sha(templates_json: str | None) -> str | None:
    if not templates_json:
        return None
    try:
        refs = json.loads(templates_json)
    except ValueError:
        return None
    shas = [str(r.get("sha256")) for r in refs.values() if isinstance(r, dict)]
    return ";".join(shas) or None


def _condition(m: Mapping[str, Any], role: str | None) -> str:
    """The protocol's condition, or for a match from before protocols who played whom."""
    cond = m["m_study_condition"]
    if cond:
        return str(cond)
    s = m["m_striker_agent"] if m["m_striker_kind"] != "human" else "person"
    k = m["m_keeper_agent"] if m["m_keeper_kind"] != "human" else "person"
    return f"{s}-vs-{k}" if role else "agents"


def trial_rows(conn: sqlite3.Connection) -> list[dict[str, Any]]:
    """The tidy per-trial table: one dict per trial of a match with a participant.

    Every trial of a participant is a row, practice and excluded ones too; ``data``
    (0/1) says which are data trials. Ordered by participant, block, trial.
    """
    sql = (
        f"SELECT {_select(conn, 'm', 'matches', _MATCH_COLUMNS)}, "
        f"{_select(conn, 't', 'trials', _TRIAL_COLUMNS)}"
        " FROM trials t JOIN matches m ON m.id = t.match_id WHERE m.participant IS NOT NULL"
    )
    cur = conn.cursor()
    cur.row_factory = sqlite3.Row
    out = []
    for r in cur.execute(sql):
        m = dict(zip(r.keys(), tuple(r), strict=True))
        role = participant_role(m["m_striker_kind"], m["m_keeper_kind"])
        opponent = m["m_keeper_agent"] if role == "striker" else m["m_striker_agent"]
        first = m["m_study_first_trial"] or 0
        practice = int(bool(m["m_study_practice"]))
        seat_held = m["t_seat_held"]
        out.append(
            {
                "participant": m["m_participant"],
                "session": m["m_study_session"],
                "condition": _condition(m, role),
                "block": m["m_study_block"],
                "block_name": m["m_study_block_name"],
                "trial": first + m["t_idx"],
                "block_trials": m["m_study_block_trials"],
                "role": role,
                "opponent": opponent,
                "templates_sha256": _templates_sha(m["m_templates_json"]),
                "outcome": m["t_outcome"],
                "success": int(m["t_outcome"] == "goal"),
                "duration_s": m["t_duration_s"],
                "kick_time_s": m["t_kick_time_s"],
                "final_d_star_m": m["t_final_d_star_m"],
                "seat_held": seat_held,
                "practice": practice,
                "data": int(
                    is_data_trial(
                        {
                            "participant": m["m_participant"],
                            "study_practice": practice,
                            "seat_held": seat_held,
                        }
                    )
                ),
                "match_id": m["m_id"],
                "match_trial": m["t_idx"],
                "seed": m["t_seed"],
                "protocol_digest": m["m_protocol_digest"],
                "match_status": m["m_status"],
                "end_reason": m["m_end_reason"],
                "recorded_at": m["t_recorded_at"],
                "_created_at": m["m_created_at"],
            }
        )
    out.sort(
        key=lambda x: (
            str(x["participant"]),
            x["session"] or "",
            -1 if x["block"] is None else x["block"],
            x["_created_at"],
            x["trial"],
        )
    )
    for x in out:
        del x["_created_at"]
    return out


@dataclass(frozen=True, slots=True)
class Run:
    """A participant's block of data trials in one condition: a run of the paper's."""

    participant: str
    condition: str
    role: str | None
    opponent: str | None
    session: str | None
    block: int | None
    outcomes: tuple[str, ...]  # in block-trial order
    match_trials: tuple[tuple[str, int], ...]  # (match id, trial index) of each outcome

    @property
    def goals(self) -> int:
        return sum(o == "goal" for o in self.outcomes)

    @property
    def rate(self) -> float:
        return self.goals / len(self.outcomes)


def _run_key(r: Mapping[str, Any]) -> tuple[Any, ...]:
    unit = r["block"] if r["block"] is not None else r["match_id"]
    return (r["participant"], r["condition"], r["session"], unit)


def runs(rows: Iterable[Mapping[str, Any]]) -> list[Run]:
    """The data trials grouped into runs: participant, session, block (and condition).

    A block resumed in a new match continues its run. Rows from before protocols (no
    block) form one run per participant, condition and match.
    """
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for r in rows:
        if not r["data"]:
            continue
        groups.setdefault(_run_key(r), []).append(r)
    out = []
    for (p, cond, session, _), rs in groups.items():
        rs = sorted(rs, key=lambda x: x["trial"])
        out.append(
            Run(
                participant=str(p),
                condition=str(cond),
                role=rs[0]["role"],
                opponent=rs[0]["opponent"],
                session=session,
                block=rs[0]["block"],
                outcomes=tuple(str(x["outcome"]) for x in rs),
                match_trials=tuple((str(x["match_id"]), int(x["match_trial"])) for x in rs),
            )
        )
    out.sort(key=lambda u: (u.condition, u.participant, u.session or "", u.block or 0))
    return out


def participant_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The per-participant summary: one row per participant and condition."""
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((str(r["participant"]), str(r["condition"])), []).append(r)
    out = []
    for (p, cond), rs in sorted(groups.items()):
        data = [r for r in rs if r["data"]]
        goals = sum(r["success"] for r in data)
        times = [r["recorded_at"] for r in rs]
        digests = sorted({str(r["protocol_digest"]) for r in rs if r["protocol_digest"]})
        out.append(
            {
                "participant": p,
                "condition": cond,
                "role": rs[0]["role"],
                "opponent": rs[0]["opponent"],
                "data_trials": len(data),
                "goals": goals,
                "success_rate": round(goals / len(data), 6) if data else None,
                "conceded": sum(r["outcome"] == "conceded" for r in data),
                "timeouts": sum(r["outcome"] == "timeout" for r in data),
                "practice_trials": sum(bool(r["practice"]) for r in rs),
                "excluded_trials": sum(not r["practice"] and not r["data"] for r in rs),
                "blocks": len({_run_key(r) for r in data}),
                "protocol_digest": ";".join(digests) or None,
                "first_recorded_at": min(times),
                "last_recorded_at": max(times),
            }
        )
    return out


def to_csv(rows: Iterable[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """Rows as CSV text with a header; None is an empty cell, floats as stored."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow(["" if r[c] is None else r[c] for c in columns])
    return buf.getvalue()


def open_read_only(path: str) -> sqlite3.Connection:
    """A read-only connection to a records file (an export never writes or creates one)."""
    from pathlib import Path

    conn = sqlite3.connect(f"{Path(path).resolve().as_uri()}?mode=ro", uri=True, timeout=30.0)
    conn.row_factory = sqlite3.Row
    return conn
