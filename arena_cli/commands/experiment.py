"""``arena experiment learning``: does BIS's online learning help, paired over sets?

Every variant V is played as ``bis:V`` and ``bis:V+no-update`` against every
keeper in one tournament (``tournament.learning``); the records go to
``--db`` under a name derived from the spec, so running the same command again
reads the finished sets back (``--fresh`` plays them again). ``--backend ray`` plays
the sets on Ray as ``arena tournament`` does, with the same records
(``arena_cli/commands/backend_option.py``); ``--diagnostics`` replays on local processes.

``arena experiment learning-pool DB... --variants V`` plays nothing: it pairs the sets
that ``arena experiment learning`` or ``arena tournament`` runs stored in the given
databases (``tournament.learning.pooled_sets``) and writes the same JSON and markdown.
"""

from __future__ import annotations

import argparse
import sqlite3
import sys
from pathlib import Path

from arena_cli.commands.backend_option import add_backend_options, backend_from
from arena_cli.commands.common import non_negative_int, positive_int, write_json
from arena_cli.errors import UsageError
from tournament import learning, learning_diagnostics, learning_report
from tournament.plan import BackendError, SpecError, TournamentSpec
from tournament.runner import SetFailed, default_workers, run_tournament
from tournament.store import DEFAULT_DB, RecordError, Records


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "experiment",
        help="measured experiments: 'learning' (BIS learning minus no-update, paired)",
        description="Measured experiments on the agents.",
    )
    kinds = p.add_subparsers(dest="experiment", required=True, metavar="EXPERIMENT")
    q = kinds.add_parser(
        "learning",
        help="bis:V minus bis:V+no-update per keeper, paired sets, 95%% intervals",
        description="For each BIS variant, the learning striker against its no-update control "
        "on the same set seeds, per keeper: the paired per-set difference with a 95% "
        "Student-t interval, and figure 7's blocks with intervals.",
    )
    q.add_argument(
        "--variants",
        default="default",
        metavar="NAMES",
        help="comma-separated BIS variants ('default' is plain bis; combine with +, e.g. "
        "mean or m8+exec-dt); default: default",
    )
    q.add_argument(
        "--keepers",
        default=",".join(learning.DEFAULT_KEEPERS),
        metavar="NAMES",
        help=f"comma-separated keepers (default: {','.join(learning.DEFAULT_KEEPERS)})",
    )
    q.add_argument("--sets", type=positive_int, default=20, help="sets per cell (default: 20)")
    q.add_argument("--trials", type=positive_int, default=25, help="trials per set (default: 25)")
    q.add_argument("--seed", type=non_negative_int, default=2026, help="seed (default: 2026)")
    q.add_argument(
        "--diagnostics",
        type=non_negative_int,
        default=0,
        metavar="N",
        help="replay the first N sets of each pairing for BIS's counters (default: 0)",
    )
    q.add_argument("--out", metavar="DIR", help="write learning.md and the figures to DIR")
    q.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH ('-': stdout)")
    q.add_argument("--workers", type=positive_int, default=None, help="default: one per core")
    add_backend_options(q)
    q.add_argument("--db", default=DEFAULT_DB, metavar="PATH", help=f"default: {DEFAULT_DB}")
    q.add_argument("--fresh", action="store_true", help="play every set again")
    q.add_argument("--no-progress", action="store_true", help="no progress bar")
    q.set_defaults(func=run_learning)
    r = kinds.add_parser(
        "learning-pool",
        help="the learning cells of sets stored by separate commands (plays nothing)",
        description="Pairs the sets stored in the given databases by set seed (any tournament "
        "of this seed and trials, index below --sets) and writes the same JSON and markdown "
        "as 'learning'. A pairing stored twice with different outcomes is an error.",
    )
    r.add_argument("db", nargs="+", help="databases to read the sets from")
    r.add_argument("--variants", required=True, metavar="NAMES", help="as 'learning' takes them")
    r.add_argument(
        "--keepers",
        default=",".join(learning.DEFAULT_KEEPERS),
        metavar="NAMES",
        help="comma-separated keepers (default: the ten of 'learning')",
    )
    r.add_argument("--sets", type=positive_int, default=20, help="sets per cell (default: 20)")
    r.add_argument("--trials", type=positive_int, default=25, help="trials per set (default: 25)")
    r.add_argument("--seed", type=non_negative_int, default=2026, help="seed (default: 2026)")
    r.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH ('-': stdout)")
    r.add_argument("--out", metavar="DIR", help="write learning.md and the figures to DIR")
    r.set_defaults(func=run_learning_pool)


def _names(text: str, what: str) -> list[str]:
    items = [v.strip() for v in text.split(",")]
    if not items or any(not v for v in items):
        raise UsageError(f"--{what} has an empty name: {text!r}")
    if len(set(items)) != len(items):
        raise UsageError(f"--{what} names one twice: {text!r}")
    return items


def run_learning(args: argparse.Namespace) -> int:
    variants = _names(args.variants, "variants")
    keepers = _names(args.keepers, "keepers")
    spec = learning.tournament_spec(variants, keepers, args.sets, args.trials, args.seed)
    try:
        spec.validate()
    except SpecError as e:
        raise UsageError(str(e)) from None
    if args.diagnostics > args.sets:
        raise UsageError(f"--diagnostics {args.diagnostics} is more than --sets {args.sets}")
    workers = args.workers or default_workers()
    session = backend_from(args, workers)
    try:
        records = Records(args.db)
    except RecordError as e:
        raise UsageError(str(e)) from None
    name = spec.default_name()  # the same spec is the same tournament: its sets are reused
    with records:
        try:
            with session:
                run_tournament(
                    name,
                    spec,
                    records,
                    workers=workers,
                    backend=args.backend,
                    address=args.address,
                    resume=not args.fresh,
                    progress=not args.no_progress,
                )
        except (RecordError, BackendError) as e:
            raise UsageError(str(e)) from None
        except SetFailed as e:
            print(f"arena: error: {e}; experiment {name} in {args.db}", file=sys.stderr)
            return 1
        stored = records.sets_of(name)
    found = learning.cells(variants, keepers, stored)
    diag = (
        learning_diagnostics.diagnose(name, spec, stored, args.diagnostics, workers)
        if args.diagnostics
        else []
    )
    out = sys.stderr if args.json == "-" else sys.stdout
    print(f"experiment {name}: {len(stored)} sets ({args.db})", file=out)
    for c in found:
        eff = c.effect()
        print(
            f"{c.variant} vs {c.keeper}: learning {100 * c.rate('learn').mean:.1f}%, "
            f"no-update {100 * c.rate('control').mean:.1f}%, effect {eff.pct()} points"
            f"{' (95% above 0)' if eff.above_zero else ''}",
            file=out,
        )
    if args.json:
        write_json(args.json, learning_report.learning_json(spec, variants, found, diag))
    if args.out:
        path = learning_report.write_outputs(Path(args.out), spec, variants, found, diag)
        print(f"report: {path}", file=out)
    return 0


def run_learning_pool(args: argparse.Namespace) -> int:
    variants = _names(args.variants, "variants")
    keepers = _names(args.keepers, "keepers")
    missing = [db for db in args.db if not Path(db).is_file()]
    if missing:
        raise UsageError(f"no such database: {missing[0]}")
    try:
        pooled = learning.pooled_sets(args.db, args.seed, args.trials, args.sets)
    except (RecordError, sqlite3.Error) as e:
        raise UsageError(f"cannot read the stored sets: {e}") from None
    except ValueError as e:  # a pairing stored twice with different outcomes
        print(f"arena: error: {e}", file=sys.stderr)
        return 1
    found = learning.cells(variants, keepers, pooled)
    strikers = tuple(dict.fromkeys(n for v in variants for n in learning.striker_pair(v)))
    spec = TournamentSpec(strikers, tuple(keepers), args.sets, args.trials, args.seed)
    out = sys.stderr if args.json == "-" else sys.stdout
    for c in found:
        short = " (fewer sets)" if len(c.learn) < args.sets else ""
        print(
            f"{c.variant} vs {c.keeper}: {len(c.learn)} sets{short}, learning "
            f"{100 * c.rate('learn').mean:.1f}%, no-update {100 * c.rate('control').mean:.1f}%, "
            f"effect {c.effect().pct()} points",
            file=out,
        )
    if args.json:
        write_json(args.json, learning_report.learning_json(spec, variants, found))
    if args.out:
        path = learning_report.write_outputs(Path(args.out), spec, variants, found)
        print(f"report: {path}", file=out)
    return 0
