"""The learning experiment's diagnostics: BIS's counters over replayed sets.

``diagnose`` replays the first sets of each pairing in-process (the same seeds,
so the same trials; the outcomes are checked against the stored ones) and
reads BIS's per-trial counters: sampled sequences that reach a target region,
decisions taken by the fallback, tactics whose reached region was the expected
one (``tournament.learning`` is the experiment).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

from tournament.plan import SetTask, TournamentSpec, tasks_of
from tournament.results import BLOCK_SIZE
from tournament.sets import SetRecord


def diagnose_set(task: SetTask) -> tuple[str, str, int, tuple[str, ...], list[dict[str, int]]]:
    """Replay one set in this process; the outcomes and BIS's per-trial counters."""
    from agents.bis.striker import BisStriker
    from agents.registry import make_agent
    from arena_core.rollout import iter_set
    from arena_core.types import Role
    from tournament.sets import set_config

    striker = make_agent(task.striker, Role.STRIKER)
    keeper = make_agent(task.keeper, Role.KEEPER)
    cfg = set_config(task, striker, keeper)
    outcomes = tuple(
        p.result.outcome.value
        for p in iter_set(striker, keeper, task.trials, task.seed, cfg, keep_annotations=False)
    )
    assert isinstance(striker, BisStriker)
    return task.striker, task.keeper, task.set_index, outcomes, list(striker.diagnostics)


@dataclass(frozen=True, slots=True)
class Diagnostics:
    """BIS's counters per block of 5 trials, summed over the replayed sets of one pairing."""

    striker: str
    keeper: str
    sets: int
    blocks: tuple[dict[str, float], ...]  # reaching (of N_S), fallback, expected_reached
    matches_stored: bool

    def to_json(self) -> dict[str, object]:
        return {
            "striker": self.striker,
            "keeper": self.keeper,
            "sets": self.sets,
            "blocks": [{k: round(v, 4) for k, v in b.items()} for b in self.blocks],
            "outcomes_match_stored_sets": self.matches_stored,
        }


def diagnose(
    name: str,
    spec: TournamentSpec,
    stored: Sequence[SetRecord],
    n_sets: int,
    workers: int,
    n_s: int = 20,
) -> list[Diagnostics]:
    """Replay sets 0..n_sets-1 of every pairing (``workers`` processes) and sum the counters."""
    tasks = [t for t in tasks_of(name, spec) if t.set_index < n_sets]
    if not tasks:
        return []
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            rows = list(pool.map(diagnose_set, tasks))
    else:
        rows = [diagnose_set(t) for t in tasks]
    outcomes = {(s.striker, s.keeper, s.set_index): s.outcomes for s in stored}
    by: dict[tuple[str, str], list[tuple[int, tuple[str, ...], list[dict[str, int]]]]] = {}
    for striker, keeper, index, outs, diag in rows:
        by.setdefault((striker, keeper), []).append((index, outs, diag))
    out = []
    for (striker, keeper), played in by.items():
        same = all(outcomes.get((striker, keeper, i), outs) == outs for i, outs, _ in played)
        n_blocks = math.ceil(spec.trials / BLOCK_SIZE)
        blocks = []
        for k in range(n_blocks):
            tot: dict[str, int] = {}
            for _, _, diag in played:
                for trial in diag[k * BLOCK_SIZE : (k + 1) * BLOCK_SIZE]:
                    for key, v in trial.items():
                        tot[key] = tot.get(key, 0) + v
            dec = max(1, tot.get("decisions", 0))
            tac = max(1, tot.get("tactics", 0))
            blocks.append(
                {
                    "reaching": tot.get("reaching", 0) / dec,
                    "reaching_of": float(n_s),
                    "fallback": tot.get("fallbacks", 0) / dec,
                    "expected_reached": tot.get("reached", 0) / tac,
                    "tactics_per_trial": tot.get("tactics", 0) / max(1, BLOCK_SIZE * len(played)),
                }
            )
        out.append(Diagnostics(striker, keeper, len(played), tuple(blocks), same))
    return sorted(out, key=lambda d: (spec.strikers.index(d.striker), d.keeper))
