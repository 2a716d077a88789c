"""Tournament throughput: 1 worker vs 2 (process pool), and Ray local vs the pool.

Prints trials per second of each run and the two ratios of issue 7 (targets:
2 workers >= 1.8x one worker on a 2-core machine; Ray within 10% of the pool).
Run: .venv/bin/python benchmarks/bench_tournament.py [--sets N] [--trials T]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from tournament.plan import TournamentSpec
from tournament.runner import run_tournament
from tournament.store import Records


def timed(spec: TournamentSpec, workers: int, backend: str, db: Path) -> float:
    with Records(db) as rec:
        start = time.perf_counter()
        run_tournament("bench", spec, rec, workers=workers, backend=backend, progress=False)
        return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sets", type=int, default=8, help="sets per pairing (default 8)")
    ap.add_argument("--trials", type=int, default=5, help="trials per set (default 5)")
    ap.add_argument("--no-ray", action="store_true")
    args = ap.parse_args()
    spec = TournamentSpec(
        ("feint", "corner"), ("hag", "strategic"), args.sets, args.trials, seed=1, time_limit_s=20
    )
    n = spec.total_trials
    print(
        f"{n} trials: {len(spec.pairings)} pairings x {spec.sets} sets x {spec.trials} trials;"
        f" {os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        one = timed(spec, 1, "local", d / "one.sqlite3")
        two = timed(spec, 2, "local", d / "two.sqlite3")
        print(f"1 worker (in-process): {one:7.2f} s  {n / one:7.1f} trials/s")
        print(f"2 workers (processes): {two:7.2f} s  {n / two:7.1f} trials/s")
        print(f"speed-up 2 vs 1 workers: {one / two:.2f}x (target >= 1.8x)")
        if args.no_ray:
            return
        try:
            import ray
        except ImportError:
            print("ray: not installed, skipped")
            return
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        try:
            timed(spec, 2, "ray", d / "warm.sqlite3")  # workers start once, as on a cluster
            on_ray = timed(spec, 2, "ray", d / "ray.sqlite3")
        finally:
            ray.shutdown()
        print(f"ray local, 2 CPUs:     {on_ray:7.2f} s  {n / on_ray:7.1f} trials/s")
        print(f"ray overhead vs pool: {100 * (on_ray / two - 1):+.1f}% (target within 10%)")


if __name__ == "__main__":
    main()
