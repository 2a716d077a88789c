"""``arena export MATCH_ID --mcap out.mcap``: a recorded match as an MCAP file."""

from __future__ import annotations

import argparse
import os
import sqlite3
import sys
from pathlib import Path

from arena_cli.errors import UsageError
from server.mcap_export import ExportError, write_match


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "export", help="export a recorded match as MCAP (Foxglove), topics in docs/mcap.md"
    )
    p.add_argument("match_id", metavar="MATCH_ID", help="the match, e.g. m_1a2b3c4d5e6f")
    p.add_argument("--mcap", required=True, type=Path, metavar="PATH", help="the file to write")
    p.add_argument(
        "--db",
        type=Path,
        default=Path("data/arena.sqlite3"),
        help="the server's records (default: data/arena.sqlite3)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    db: Path = args.db
    if not db.is_file():
        raise UsageError(f"no records at {db} (--db names the server's SQLite file)")
    out: Path = args.mcap
    if out.is_dir():
        raise UsageError(f"--mcap is a directory: {out}")
    # Read-only: an export never writes to, or creates, the server's database.
    try:
        conn = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True, timeout=30.0)
    except sqlite3.Error as e:
        raise UsageError(f"cannot open {db}: {e}") from None
    tmp = out.with_name(out.name + ".part")
    try:
        with tmp.open("wb") as f:
            counts = write_match(f, conn, args.match_id)
        os.replace(tmp, out)
    except ExportError as e:
        raise UsageError(str(e)) from None
    except sqlite3.DatabaseError as e:
        raise UsageError(f"cannot read {db}: {e}") from None
    except OSError as e:
        raise UsageError(f"cannot write {out}: {e.strerror}") from None
    finally:
        conn.close()
        tmp.unlink(missing_ok=True)
    total = sum(counts.values())
    print(
        f"{args.match_id}: {counts['/trials']} trials, {total} messages on "
        f"{sum(1 for n in counts.values() if n)} topics -> {out}",
        file=sys.stderr,
    )
    return 0
