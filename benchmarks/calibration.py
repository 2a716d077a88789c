"""Calibration table: each baseline striker against HAG, with 95% Wilson intervals.

    .venv/bin/python benchmarks/calibration.py [--trials 200] [--seed 0]

Prints the markdown table that docs/game.md's "Calibration" section shows. The
game must need deception: a straight corner shot has to score clearly less
than a feint.
"""

from __future__ import annotations

import argparse
from collections import Counter

from agents.registry import make_agent
from arena_core.rollout import play_set
from tournament.ratings import wilson_interval

STRIKERS = ("corner", "feint", "random")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--keeper", default="hag")
    args = p.parse_args()
    print(
        f"| striker vs {args.keeper} | trials | goals | saved | missed | timeout "
        "| success rate | 95% interval |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---|")
    for name in STRIKERS:
        results = play_set(make_agent(name), make_agent(args.keeper), args.trials, args.seed)
        c = Counter(r.outcome.value for r in results)
        lo, hi = wilson_interval(c["goal"], args.trials)
        print(
            f"| `{name}` | {args.trials} | {c['goal']} | {c['saved']} | {c['missed']} | "
            f"{c['timeout']} | {c['goal'] / args.trials:.1%} | {lo:.1%} - {hi:.1%} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
