"""``arena play``: a headless set of trials between two in-process agents."""

from __future__ import annotations

import argparse
import sys

from arena_cli.commands.common import agent_for, non_negative_int, positive_int, write_json
from arena_cli.commands.templates_option import (
    add_templates_option,
    striker_with,
    templates_from,
    templates_used,
)
from arena_core.rollout import iter_set
from arena_core.tick import needs_of, trial_config
from arena_core.types import Role


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("play", help="play a headless set of trials in-process")
    p.add_argument("--striker", default="feint", help="striker agent name (default: feint)")
    p.add_argument("--keeper", default="hag", help="keeper agent name (default: hag)")
    p.add_argument("--trials", type=positive_int, default=5, help="number of trials (default: 5)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="set seed (default: 0)")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH ('-': stdout)")
    add_templates_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    templates = templates_from(args.templates)
    if templates is None:
        striker = agent_for(args.striker, Role.STRIKER)
    else:
        striker = striker_with(args.striker, templates)
    keeper = agent_for(args.keeper, Role.KEEPER)
    used = templates_used(args.striker, templates)
    # With --json -, stdout carries the JSON alone; the per-trial lines go to stderr.
    out = sys.stderr if args.json == "-" else sys.stdout
    trials = []
    # What each seat asks for (the strategic keeper: exact sensing), as every runner gives it.
    config = trial_config(needs_of(striker), needs_of(keeper))
    played_set = iter_set(striker, keeper, args.trials, args.seed, config, keep_annotations=False)
    for played in played_set:
        r = played.result
        trials.append(r.to_json())
        kick = "-" if r.kick_time_s is None else f"{r.kick_time_s:.2f}s"
        d = "-" if r.final_d_star_m is None else f"{r.final_d_star_m:.3f}m"
        print(
            f"trial {r.index:3d}  {r.outcome.value:7s}  duration {r.duration_s:6.2f}s  "
            f"kick {kick:>7s}  d* {d}",
            file=out,
            flush=True,
        )
    goals = sum(t["outcome"] == "goal" for t in trials)
    rate = goals / len(trials)
    with_templates = "" if used is None else f" (templates {used['file']} {used['sha256']})"
    print(
        f"{args.striker} vs {args.keeper}: {goals}/{len(trials)} goals ({rate:.1%})"
        + with_templates,
        file=out,
    )
    if args.json:
        write_json(
            args.json,
            {
                "striker": args.striker,
                "keeper": args.keeper,
                "templates": used,
                "seed": args.seed,
                "trials": trials,
                "goals": goals,
                "success_rate": rate,
            },
        )
    return 0
