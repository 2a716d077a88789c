"""The paper's experiments in simulation: Table 1, figure 7 and figure 8, plus ablations.

Each experiment is a tournament stored under its own name (``report-<key>``,
``report-quick-<key>`` for ``--quick``), so ``arena report --reuse`` reads
finished ones back instead of replaying them. An experiment whose agents are
not registered is listed in the report as not run, with the reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from tournament.plan import SpecError, TournamentSpec
from tournament.results import block_rates, mean_std
from tournament.runner import run_tournament
from tournament.sets import SetRecord
from tournament.store import Records

D_STAR_EVERY_S = 0.1
DIVE_REACH_M = 0.27  # figure 8's dotted line: the keeper's leg after a dive
SUBJECTS = 30


@dataclass(frozen=True, slots=True)
class PaperRow:
    goals: int
    trials: int
    mean_pct: float
    std_pct: float


@dataclass(frozen=True, slots=True)
class Experiment:
    key: str
    label: str
    strikers: tuple[str, ...]
    keeper: str
    sets: int
    trials: int
    paper: PaperRow | None = None
    per_subject: bool = False  # rates are per striker (one set each), not per set
    group: str = "table1"  # table1, ablation or reference


def experiments(quick: bool) -> list[Experiment]:
    subjects = 3 if quick else SUBJECTS
    sets, trials = (2, 10) if quick else (10, 25)
    hcs = tuple(f"human-model:{i}" for i in range(subjects))
    return [
        Experiment(
            "hcs-hag",
            "Human-model strikers vs HAG",
            hcs,
            "hag",
            1,
            5,
            PaperRow(61, 150, 40.67, 20.60),
            per_subject=True,
        ),
        Experiment(
            "bis-hag", "BIS vs HAG", ("bis",), "hag", sets, trials, PaperRow(138, 250, 55.20, 5.72)
        ),
        Experiment(
            "bis-strategic",
            "BIS vs strategic keeper",
            ("bis",),
            "strategic",
            sets,
            trials,
            PaperRow(92, 250, 36.80, 6.67),
        ),
        Experiment(
            "nou-hag",
            "BIS without belief updates vs HAG",
            ("bis:no-update",),
            "hag",
            sets,
            trials,
            group="ablation",
        ),
        Experiment(
            "nou-strategic",
            "BIS without belief updates vs strategic keeper",
            ("bis:no-update",),
            "strategic",
            sets,
            trials,
            group="ablation",
        ),
        Experiment(
            "rnd-hag",
            "Random tactic sequences vs HAG",
            ("bis:random",),
            "hag",
            sets,
            trials,
            group="ablation",
        ),
        Experiment("feint-hag", "feint vs HAG", ("feint",), "hag", sets, trials, group="reference"),
        Experiment(
            "feint-strategic",
            "feint vs strategic keeper",
            ("feint",),
            "strategic",
            sets,
            trials,
            group="reference",
        ),
        Experiment(
            "corner-hag", "corner vs HAG", ("corner",), "hag", sets, trials, group="reference"
        ),
        Experiment(
            "corner-strategic",
            "corner vs strategic keeper",
            ("corner",),
            "strategic",
            sets,
            trials,
            group="reference",
        ),
    ]


@dataclass(slots=True)
class Outcome:
    """What came of one experiment: its sets, or why it could not run."""

    experiment: Experiment
    sets: list[SetRecord] = field(default_factory=list)
    skipped: str | None = None

    @property
    def goals(self) -> int:
        return sum(s.goals for s in self.sets)

    @property
    def trials(self) -> int:
        return sum(s.trials for s in self.sets)

    def rates(self) -> list[float]:
        """Per-set rates; for the human-model experiment, per subject."""
        if self.experiment.per_subject:
            by: dict[str, list[SetRecord]] = {}
            for s in self.sets:
                by.setdefault(s.striker, []).append(s)
            return [sum(x.goals for x in v) / sum(x.trials for x in v) for v in by.values()]
        return [s.goals / s.trials for s in self.sets]

    def mean_std_pct(self) -> tuple[float, float]:
        m, s = mean_std(self.rates())
        return 100 * m, 100 * s

    def block_rates(self) -> list[float]:
        return block_rates(self.sets)

    def final_d_stars(self) -> list[float]:
        out = []
        for s in self.sets:
            for r in s.results:
                d = r.get("final_d_star_m")
                if isinstance(d, int | float):
                    out.append(float(d))
        return out

    def d_star_series(self) -> list[Sequence[tuple[float, float]]]:
        return [tr for s in self.sets if s.d_star is not None for tr in s.d_star]


def run_experiments(
    records: Records,
    quick: bool,
    reuse: bool,
    workers: int,
    progress: bool,
    only: Sequence[str] | None = None,
    plan: Sequence[Experiment] | None = None,
    templates: tuple[str, str] | None = None,
    backend: str = "local",
    address: str | None = None,
) -> list[Outcome]:
    """``templates``: (path, sha256) of the file the BIS strikers play from (arena report
    --templates); its experiments are stored under names of their own. ``backend``,
    ``address``: as ``run_tournament``'s (the same sets whichever plays them)."""
    outcomes = []
    for e in experiments(quick) if plan is None else plan:
        if only is not None and e.key not in only:
            continue
        spec = TournamentSpec(
            e.strikers,
            (e.keeper,),
            e.sets,
            e.trials,
            seed=2013,
            time_limit_s=30.0 if quick else None,
            d_star_every_s=D_STAR_EVERY_S,
            templates=None if templates is None else templates[0],
            templates_sha256=None if templates is None else templates[1],
        )
        try:
            spec.validate()
        except SpecError as err:
            outcomes.append(Outcome(e, skipped=str(err)))
            continue
        name = f"report-{'quick-' if quick else ''}{e.key}"
        if templates is not None:
            name += f"-templates-{templates[1]}"
        try:
            run_tournament(
                name,
                spec,
                records,
                workers=workers,
                backend=backend,
                address=address,
                resume=reuse,
                progress=progress,
            )
        except Exception as err:  # an agent that fails must not sink the whole report
            first = str(err).splitlines()[0] if str(err) else ""
            outcomes.append(
                Outcome(e, skipped=f"failed while playing: {type(err).__name__}: {first}")
            )
            continue
        outcomes.append(Outcome(e, records.sets_of(name)))
    return outcomes


def d_star_histogram(
    series: Sequence[Sequence[tuple[float, float]]],
    t_max: float,
    t_step: float = 0.25,
    d_max: float = 1.5,
    d_step: float = 0.05,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Figure 8's heat map: percent of trials that recorded each (time, d*) bin at least once.

    Returns (percent[d_bin, t_bin], t_edges, d_edges). A trial counts once per
    bin however many of its samples fall there.
    """
    t_edges = np.arange(0.0, t_max + t_step, t_step)
    d_edges = np.arange(0.0, d_max + d_step, d_step)
    counts = np.zeros((len(d_edges) - 1, len(t_edges) - 1))
    for tr in series:
        if not tr:
            continue
        arr = np.asarray(tr, dtype=float)
        ti = np.clip(np.searchsorted(t_edges, arr[:, 0], side="right") - 1, 0, len(t_edges) - 2)
        di = np.clip(np.searchsorted(d_edges, arr[:, 1], side="right") - 1, 0, len(d_edges) - 2)
        keep = arr[:, 0] < t_edges[-1]
        hit = np.zeros_like(counts, dtype=bool)
        hit[di[keep], ti[keep]] = True
        counts += hit
    n = max(1, len(series))
    return 100.0 * counts / n, t_edges, d_edges
