"""``arena report``: the paper's Table 1, figures 7 and 8 and the ablations, in simulation."""

from __future__ import annotations

import argparse
import sys

from arena_cli.commands.backend_option import add_backend_options, backend_from
from arena_cli.commands.common import positive_int
from arena_cli.commands.templates_option import add_templates_option, templates_from
from arena_cli.errors import UsageError
from tournament.paper import experiments, run_experiments
from tournament.paper_report import write_paper_report
from tournament.plan import BackendError
from tournament.runner import default_workers
from tournament.store import DEFAULT_DB, RecordError, Records


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "report",
        help="reproduce the paper's Table 1 and figures 7 and 8 (markdown and PNGs)",
        description="Run (or with --reuse, read back) the paper's three experiments, the "
        "ablations and reference strikers, and write a markdown report with plots.",
    )
    p.add_argument(
        "--out", default="docs/report", metavar="DIR", help="output (default: docs/report)"
    )
    p.add_argument("--quick", action="store_true", help="a small version: 3 subjects, 2 sets of 10")
    p.add_argument(
        "--reuse",
        action="store_true",
        help="read experiments already stored; play only what is missing",
    )
    p.add_argument(
        "--only",
        metavar="KEYS",
        help="comma-separated experiment keys: " + ", ".join(e.key for e in experiments(False)),
    )
    p.add_argument(
        "--db", default=DEFAULT_DB, metavar="PATH", help=f"database (default: {DEFAULT_DB})"
    )
    p.add_argument("--workers", type=positive_int, default=None, help="default: one per core")
    add_backend_options(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_templates_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    only = None
    if args.only:
        only = [k.strip() for k in args.only.split(",")]
        known = {e.key for e in experiments(args.quick)}
        bad = [k for k in only if k not in known]
        if bad:
            raise UsageError(f"unknown experiment {bad[0]!r}; known: {', '.join(sorted(known))}")
    f = templates_from(args.templates)
    templates = None if f is None else (str(f.path.resolve()), f.digest)
    workers = args.workers or default_workers()
    session = backend_from(args, workers)
    try:
        records = Records(args.db)
    except RecordError as e:
        raise UsageError(str(e)) from None
    try:
        with records, session:  # one Ray for every experiment of the report
            outcomes = run_experiments(
                records,
                quick=args.quick,
                reuse=args.reuse,
                workers=workers,
                progress=not args.no_progress,
                only=only,
                templates=templates,
                backend=args.backend,
                address=args.address,
            )
    except BackendError as e:
        raise UsageError(str(e)) from None
    path = write_paper_report(args.out, outcomes, args.quick)
    for o in outcomes:
        if o.skipped:
            print(f"not run: {o.experiment.label}: {o.skipped}", file=sys.stderr)
        else:
            m, s = o.mean_std_pct()
            print(f"{o.experiment.label}: {o.goals}/{o.trials} ({m:.2f}% ±{s:.2f})")
    if f is not None:
        print(f"BIS templates: {f.name} (sha256 {f.digest})")
    print(f"report: {path}")
    return 0
