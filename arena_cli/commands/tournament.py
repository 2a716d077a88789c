"""``arena tournament``: every striker against every keeper, in sets with fixed seeds.

Records go to the SQLite database (``--db``, the server's file by default)
under the tournament's name, so an interrupted run continues with
``--resume`` and a finished one is read back rather than replayed. With
``--via URL`` every set is a lockstep match on a running server instead,
with the same outcomes. An agent that crashes ends the run with one line
(``arena: error: ...``, status 1); the sets finished by then stay stored.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

from arena_cli.commands.common import non_negative_int, positive_int, write_json
from arena_cli.commands.templates_option import (
    add_templates_option,
    check_templated,
    templates_from,
)
from arena_cli.errors import UsageError
from tournament.plan import SpecError, TournamentSpec, load_config, spec_from_mapping
from tournament.ratings import wilson_interval
from tournament.results import grouped, tournament_json
from tournament.runner import (
    BACKENDS,
    BackendError,
    SetFailed,
    default_workers,
    run_tournament,
)
from tournament.store import DEFAULT_DB, RecordError, Records


def positive_seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v) or v <= 0 or v > 3600:
        raise argparse.ArgumentTypeError(f"must be in (0, 3600] seconds: {text!r}")
    return v


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "tournament",
        help="play every striker against every keeper in sets of trials",
        description="Play every striker against every keeper in sets of trials with fixed seeds; "
        "records are stored in SQLite so an interrupted tournament resumes.",
    )
    p.add_argument("--striker", metavar="NAMES", help="striker agents, comma-separated")
    p.add_argument("--keeper", metavar="NAMES", help="keeper agents, comma-separated")
    p.add_argument("--config", metavar="FILE", help="the tournament as a TOML or JSON file")
    p.add_argument("--sets", type=positive_int, help="sets per pairing (default: 10)")
    p.add_argument("--trials", type=positive_int, help="trials per set (default: 25)")
    p.add_argument("--seed", type=non_negative_int, help="tournament seed (default: 0)")
    p.add_argument(
        "--time-limit", type=positive_seconds, metavar="S", help="trial time limit in seconds"
    )
    p.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH ('-': stdout)")
    p.add_argument("--report", metavar="DIR", help="write a markdown report with plots to DIR")
    p.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="worker processes, or with --via matches at a time (default: one per core)",
    )
    p.add_argument("--backend", choices=BACKENDS, default="local", help="local (default) or ray")
    p.add_argument("--address", metavar="ADDR", help="Ray cluster address (with --backend ray)")
    p.add_argument(
        "--via",
        metavar="URL",
        help="play every set as a lockstep match on the server at URL (http://HOST:PORT), "
        "the agents joining from here; --workers matches at a time",
    )
    p.add_argument(
        "--admin-token",
        metavar="T",
        help="the server's admin token, to create matches (with --via)",
    )
    p.add_argument(
        "--db", metavar="PATH", default=DEFAULT_DB, help=f"database (default: {DEFAULT_DB})"
    )
    p.add_argument(
        "--name", metavar="NAME", help="tournament name (default: derived from the spec)"
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep the sets already stored under this name and play only the rest",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-batch",
        action="store_true",
        help="play every set on its own (by default the sets whose agents both have a "
        "batched form play together in arena_core.batch; the same results)",
    )
    add_templates_option(p)
    p.set_defaults(func=run)


def with_templates(spec: TournamentSpec, path: str | None) -> TournamentSpec:
    """The spec whose BIS strikers play from ``path`` (or the config's ``templates``).

    The file's digest goes into the spec, so its default name (and its records)
    differ from the shipped templates' run, and a resumed run checks the file.
    """
    path = path or spec.templates
    if path is None:
        return spec
    f = templates_from(path)
    assert f is not None
    check_templated(list(spec.strikers), f)
    if spec.templates_sha256 not in (None, f.digest) and spec.templates == str(f.path.resolve()):
        raise UsageError(
            f"{path} changed since the tournament began (sha256 {f.digest}, "
            f"not {spec.templates_sha256})"
        )
    return dataclasses.replace(spec, templates=str(f.path.resolve()), templates_sha256=f.digest)


def templates_json(spec: TournamentSpec) -> dict[str, str] | None:
    if spec.templates is None or spec.templates_sha256 is None:
        return None
    return {"file": Path(spec.templates).name, "sha256": spec.templates_sha256}


def _spec(args: argparse.Namespace, records: Records) -> tuple[TournamentSpec, str | None]:
    numbers = {
        k: v
        for k, v in (
            ("sets", args.sets),
            ("trials", args.trials),
            ("seed", args.seed),
            ("time_limit_s", args.time_limit),
        )
        if v is not None
    }
    if args.config:
        if args.striker or args.keeper:
            raise UsageError("give --striker/--keeper or --config, not both")
        spec, name = load_config(args.config)
        if numbers:
            spec = spec_from_mapping({**spec.to_json(), **numbers}, args.config)
        return spec, name
    if not args.striker and not args.keeper:
        if args.resume and args.name:
            stored = records.spec_of(args.name)
            if stored is None:
                raise UsageError(f"no tournament named {args.name!r} in {args.db}")
            return stored, args.name
        raise UsageError("give --striker and --keeper, or --config FILE")
    if not args.striker or not args.keeper:
        raise UsageError("give both --striker and --keeper")
    return spec_from_mapping(
        {"strikers": args.striker, "keepers": args.keeper, **numbers}, "arguments"
    ), None


def run(args: argparse.Namespace) -> int:
    if args.address and args.backend != "ray":
        raise UsageError("--address needs --backend ray")
    if args.via and args.backend != "local":
        raise UsageError("--via plays through a server; it does not combine with --backend ray")
    if args.admin_token and not args.via:
        raise UsageError("--admin-token needs --via")
    try:
        records = Records(args.db)
    except RecordError as e:
        raise UsageError(str(e)) from None
    with records:
        try:
            spec, file_name = _spec(args, records)
            spec = with_templates(spec, args.templates)
            spec.validate()
        except SpecError as e:
            raise UsageError(str(e)) from None
        name = args.name or file_name or spec.default_name()
        workers = args.workers or default_workers()
        try:
            stats = run_tournament(
                name,
                spec,
                records,
                workers=workers,
                backend=args.backend,
                address=args.address,
                resume=args.resume,
                progress=not args.no_progress,
                via=args.via,
                admin_token=args.admin_token,
                batch=not args.no_batch,
            )
        except (RecordError, BackendError) as e:  # BackendError: also --via's
            raise UsageError(str(e)) from None
        except SetFailed as e:
            # Not a usage error: the tournament ran and an agent failed. One line, status 1.
            print(f"arena: error: {e}; tournament {name} in {args.db}", file=sys.stderr)
            return 1
        sets = records.sets_of(name)
    out = sys.stderr if args.json == "-" else sys.stdout
    print(
        f"tournament {name}: {stats.played_sets} sets played, {stats.skipped_sets} already stored "
        f"({args.db})",
        file=out,
    )
    for striker, keeper, ss in grouped(spec, sets):
        goals = sum(s.goals for s in ss)
        trials = sum(s.trials for s in ss)
        lo, hi = wilson_interval(goals, trials)
        print(
            f"{striker} vs {keeper}: {goals}/{trials} goals ({goals / trials:.1%}, "
            f"95% CI {lo:.1%}-{hi:.1%})",
            file=out,
        )
    data = tournament_json(spec, sets)
    used = templates_json(spec)
    if used is not None:
        data["templates"] = used
        print(f"BIS templates: {used['file']} (sha256 {used['sha256']})", file=out)
    if args.json:
        write_json(args.json, data)
    if args.report:
        from tournament.markdown import write_tournament_report

        path = write_tournament_report(args.report, name, spec, sets)
        print(f"report: {path}", file=out)
    return 0
