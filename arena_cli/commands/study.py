"""``arena study export|report|rehearse``: a study's tables, its Table 1 and figures, a rehearsal.

``export`` and ``report`` read a server's SQLite records (read-only, never creating one);
``rehearse`` runs a server and headless browsers playing people-like participants
(tournament/rehearsal.py). docs/study.md, "Records and exports", documents the tables.
"""

from __future__ import annotations

import argparse
import sqlite3
import sys
from pathlib import Path

from arena_cli.commands.common import positive_int
from arena_cli.errors import UsageError


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "study", help="a user study's exports, its report (Table 1, figures 7-8), a rehearsal"
    )
    cmds = p.add_subparsers(dest="study_command", required=True, metavar="STUDY_COMMAND")

    e = cmds.add_parser(
        "export", help="trials.csv (one row per trial) and participants.csv from the records"
    )
    e.add_argument("--db", required=True, type=Path, metavar="PATH", help="the server's records")
    e.add_argument("--out", required=True, type=Path, metavar="DIR", help="where to write")
    e.set_defaults(func=run_export)

    r = cmds.add_parser(
        "report", help="Table 1 and figures 7 and 8 from the participants' trials alone"
    )
    r.add_argument("--db", required=True, type=Path, metavar="PATH", help="the server's records")
    r.add_argument("--out", required=True, type=Path, metavar="DIR", help="report.md and PNGs")
    r.add_argument("--json", type=Path, metavar="FILE", help="also the numbers as JSON")
    r.set_defaults(func=run_report)

    h = cmds.add_parser(
        "rehearse",
        help="people-like participants play the protocol in headless Chromium, then the report",
    )
    h.add_argument("--participants", type=positive_int, default=2, metavar="N")
    h.add_argument("--browsers", type=positive_int, default=1, metavar="M", help="pages at once")
    h.add_argument(
        "--protocol",
        type=Path,
        default=Path("studies/paper2013.toml"),
        metavar="FILE",
        help="the study protocol (default: studies/paper2013.toml)",
    )
    h.add_argument("--db", required=True, type=Path, metavar="PATH", help="records to write")
    h.add_argument("--out", type=Path, metavar="DIR", help="the report (default: DB's dir/report)")
    h.add_argument("--port", type=positive_int, default=None, help="server port (default: free)")
    h.add_argument("--seed", type=int, default=0, help="the participants' human models")
    h.set_defaults(func=run_rehearse)


def _open(db: Path) -> sqlite3.Connection:
    from server.study_data import open_read_only

    if not db.is_file():
        raise UsageError(f"no records at {db} (--db names the server's SQLite file)")
    try:
        conn = open_read_only(str(db))
        conn.execute("SELECT 1 FROM trials LIMIT 1")
    except sqlite3.Error as err:
        raise UsageError(f"cannot read {db}: {err}") from None
    return conn


def run_export(args: argparse.Namespace) -> int:
    from server.study_data import (
        PARTICIPANT_COLUMNS,
        TRIAL_COLUMNS,
        participant_rows,
        to_csv,
        trial_rows,
    )

    conn = _open(args.db)
    try:
        rows = trial_rows(conn)
    finally:
        conn.close()
    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "trials.csv").write_text(to_csv(rows, TRIAL_COLUMNS), encoding="utf-8")
        people = participant_rows(rows)
        (out / "participants.csv").write_text(to_csv(people, PARTICIPANT_COLUMNS), encoding="utf-8")
    except OSError as err:
        raise UsageError(f"cannot write under {out}: {err.strerror}") from None
    data = sum(r["data"] for r in rows)
    print(
        f"{len(rows)} trials ({data} data trials) of {len({r['participant'] for r in rows})} "
        f"participants -> {out / 'trials.csv'}, {out / 'participants.csv'}"
    )
    return 0


def run_report(args: argparse.Namespace) -> int:
    from tournament.study_report import study_report, write_study_report

    conn = _open(args.db)
    try:
        rep = study_report(conn)
    finally:
        conn.close()
    path = write_study_report(rep, args.out, str(args.db), args.json)
    for row in rep.table1:
        iv = row.interval
        if iv is None:
            continue
        print(
            f"{row.condition}: {row.goals}/{row.trials}, {100 * iv.mean:.2f}% ±{100 * iv.sd:.2f} "
            f"over {len(row.rates)} {row.unit}s (95%: {100 * iv.low:.1f}-{100 * iv.high:.1f}%)"
        )
    print(f"{rep.trials_read} trials read, {rep.data_trials} data trials; report: {path}")
    if not rep.data_trials:
        print("no data trials in these records", file=sys.stderr)
    return 0


def run_rehearse(args: argparse.Namespace) -> int:
    from tournament.rehearsal import RehearsalError, rehearse

    if not args.protocol.is_file():
        raise UsageError(f"no protocol file at {args.protocol}")
    try:
        summary, ok = rehearse(
            protocol=args.protocol,
            db=args.db,
            participants=args.participants,
            browsers=args.browsers,
            out=args.out or args.db.parent / "report",
            port=args.port,
            seed=args.seed,
        )
    except RehearsalError as err:
        raise UsageError(str(err)) from None
    print(summary)
    return 0 if ok else 1
