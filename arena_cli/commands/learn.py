"""``arena learn``: shaping templates from demonstrations (section 3.2).

arena learn --out templates.json.gz                 # from the shipped demonstrations
arena learn --demos traces/ --out mine.json.gz      # a directory of trace JSON files
arena learn --demos data/arena.sqlite3 --out mine.json.gz   # trials the server stored
arena learn --demos http://127.0.0.1:8000 --participant P07 --out p07.json.gz
arena learn --record-defaults                       # re-record and re-learn agents/data

From the server's records (its SQLite file or a running server's REST API)
every stored trial with a trace can serve, whoever played the striker; the
filters narrow that, and the command prints how many trials it read, kept,
and why it dropped the others.
"""

from __future__ import annotations

import argparse
import gzip
import json
import time
from pathlib import Path

from agents.bis import templates as tpl
from agents.bis.demonstrations import (
    Demonstration,
    DemonstrationError,
    demonstration_set_json,
    is_sqlite,
    load_demonstrations,
)
from agents.bis.server_trials import (
    SEAT_KINDS,
    TrialFilter,
    rest_trials,
    select,
    sqlite_trials,
)
from arena_cli.errors import UsageError


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0: {text!r}")
    return v


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("learn", help="learn BIS shaping templates from demonstrations")
    p.add_argument(
        "--demos",
        metavar="SOURCE",
        help="the server's SQLite file, a running server (http://HOST:PORT), a trace JSON "
        "file or directory, or a demonstration set (default: the shipped demonstrations)",
    )
    p.add_argument("--participant", metavar="P", help="only this participant's trials (records)")
    p.add_argument(
        "--role",
        choices=["striker"],
        default="striker",
        help="whose trials: the striker's (BIS learns a striker; the only choice)",
    )
    p.add_argument("--match", metavar="ID", help="only this match's trials (records)")
    p.add_argument(
        "--seat-kind",
        action="append",
        choices=SEAT_KINDS,
        metavar="KIND",
        help="only trials whose striker seat was of this kind: human, remote_agent or agent "
        "(repeatable; default: every kind)",
    )
    p.add_argument(
        "--all",
        action="store_true",
        help="also the unsuccessful trials (default: the successful ones only)",
    )
    p.add_argument("--out", metavar="PATH", help="template file to write (.json or .json.gz)")
    p.add_argument("--delta", type=_positive_float, default=tpl.reg.DELTA,
                   help=f"region distance threshold (default {tpl.reg.DELTA})")  # fmt: skip
    p.add_argument("--psi", type=_positive_float, default=tpl.tac.PSI,
                   help=f"activity threshold (default {tpl.tac.PSI})")  # fmt: skip
    p.add_argument("--c", type=_positive_float, default=tpl.tac.C_BOUND,
                   help=f"response bound constant, >= 1 (default {tpl.tac.C_BOUND})")  # fmt: skip
    p.add_argument(
        "--record-defaults",
        action="store_true",
        help="play the human-model subjects against HAG, keep the goals, and rewrite "
        "agents/data/demonstrations.json.gz and agents/data/templates.json.gz",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.c < 1:
        raise UsageError(f"--c must be >= 1, got {args.c}")
    if args.psi >= 1:
        raise UsageError(f"--psi must be below 1 (inputs are in [-1, 1]), got {args.psi}")
    params = tpl.LearnParams(psi=args.psi, c=args.c, delta=args.delta)
    if args.record_defaults:
        return _record_defaults(params)
    if not args.out:
        raise UsageError("--out PATH is required (or --record-defaults)")
    source = args.demos or str(tpl.data_path(tpl.DEFAULT_DEMONSTRATIONS))
    try:
        demos = _demonstrations(source, args)
        if not demos:
            hint = "" if args.all else " (only successful trials count; --all keeps the others)"
            raise UsageError(f"no demonstrations to learn from in {source}{hint}")
        templates = tpl.learn(demos, params)
    except (DemonstrationError, tpl.TemplateError) as e:
        raise UsageError(str(e)) from None
    _save(templates, args.out)
    _print(templates)
    return 0


def _demonstrations(source: str, args: argparse.Namespace) -> list[Demonstration]:
    flt = TrialFilter(
        participant=args.participant,
        match_id=args.match,
        seat_kinds=None if not args.seat_kind else frozenset(args.seat_kind),
        include_unsuccessful=args.all,
    )
    if source.startswith(("http://", "https://")):
        trials = rest_trials(source)
    elif is_sqlite(Path(source)):
        trials = sqlite_trials(Path(source))
    else:
        if args.participant or args.match or args.seat_kind:
            raise UsageError(
                "--participant, --match and --seat-kind select among the server's records "
                "(its SQLite file or http://HOST:PORT)"
            )
        return load_demonstrations(source, successful_only=not args.all)
    sel = select(trials, flt, source)
    for line in sel.lines():
        print(line, flush=True)
    return sel.kept


def _save(templates: tpl.Templates, out: str) -> None:
    try:
        tpl.save(templates, out)
    except OSError as e:
        raise UsageError(f"cannot write {out}: {e.strerror}") from None


def _print(t: tpl.Templates) -> None:
    s = t.summary()
    print(
        f"demonstrations {s['demonstrations']}  tactics {s['tactics']}  regions {s['regions']}  "
        f"target regions {s['target_regions']}  (paper: 29, 320, 134)"
    )
    print(f"learned in {t.learn_seconds * 1000:.1f} ms")


def _record_defaults(params: tpl.LearnParams) -> int:
    from agents.bis.recording import RecordingPlan, record

    plan = RecordingPlan()
    start = time.perf_counter()
    demos, played = record(plan)
    took = time.perf_counter() - start
    print(
        f"recorded {played} human-model trials against hag in {took:.1f} s; kept {len(demos)} goals"
    )
    demo_path = tpl.data_path(tpl.DEFAULT_DEMONSTRATIONS)
    doc = demonstration_set_json(demos, {"recording": plan.to_json(), "trials_played": played})
    text = json.dumps(doc, separators=(",", ":")).encode("utf-8")
    Path(demo_path).parent.mkdir(parents=True, exist_ok=True)
    with open(demo_path, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0) as f:
        f.write(text)
    # Learn from the file just written, so the shipped templates are exactly its templates.
    templates = tpl.learn(load_demonstrations(demo_path), params)
    out = tpl.data_path(tpl.DEFAULT_TEMPLATES)
    _save(templates, str(out))
    print(f"wrote {demo_path} and {out}")
    _print(templates)
    return 0
