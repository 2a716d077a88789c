"""Table 1, figure 7 and figure 8 of the paper, counted from a study's records.

Pure functions of the runs of ``server.study_data`` (and, for figure 8, of the stored
traces): ``arena study report`` (tournament/study_report.py) writes what they return.

Table 1, as the paper defines its rows (section 5.2):
  - a condition where people are the strikers (HCSs vs HAG): the mean and sample sd of
    the per-person success rates (each person's data trials in the condition pooled);
  - a condition where a person keeps goal against BIS (ISS vs EHCG): the mean and sample
    sd of the per-run rates, a run being one block (25 trials in the paper).
The 95% interval of the mean follows the sample (``mean_interval``).
"""

from __future__ import annotations

import json
import math
import sqlite3
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from server.study_data import Run
from tournament.ratings import wilson_interval
from tournament.results import BLOCK_SIZE, mean_std
from tournament.sets import d_star_series

BOOTSTRAP_BELOW = 20  # units: under this many, the interval is a bootstrap's
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 2013
D_STAR_EVERY_S = 0.1  # as tournament/paper.py samples figure 8


@dataclass(frozen=True, slots=True)
class PaperValue:
    label: str
    goals: int
    trials: int
    mean_pct: float
    sd_pct: float


# The paper's Table 1, by the condition names of studies/paper2013.toml; a condition of
# another name matches by who the person played (role, opponent).
PAPER = {
    "hcs-vs-hag": PaperValue("HCSs vs HAG", 61, 150, 40.67, 20.60),
    "bis-vs-person": PaperValue("ISS vs EHCG", 92, 250, 36.80, 6.67),
}
PAPER_BY_SEAT = {("striker", "hag"): "hcs-vs-hag", ("keeper", "bis"): "bis-vs-person"}
PAPER_AGENTS_ONLY = PaperValue("ISS vs HAG", 138, 250, 55.20, 5.72)  # no person: not a study row


def paper_value(condition: str, role: str | None, opponent: str | None) -> PaperValue | None:
    if condition in PAPER:
        return PAPER[condition]
    base = (opponent or "").partition(":")[0]
    key = PAPER_BY_SEAT.get((role or "", base))
    return None if key is None else PAPER[key]


@dataclass(frozen=True, slots=True)
class MeanInterval:
    mean: float
    sd: float
    low: float
    high: float
    method: str


def mean_interval(values: Sequence[float], goals: int, trials: int) -> MeanInterval | None:
    """The mean of ``values`` (rates of units) with a 95% interval chosen by the sample.

    - one unit, or units that all have the same rate: the units say nothing about the
      spread, so the interval is Wilson's over the pooled trials (``goals``/``trials``);
    - fewer than ``BOOTSTRAP_BELOW`` units: rates are bounded and lumpy (multiples of
      1/5 for five trials) and the sample too small for the t's normal mean, so a
      percentile bootstrap of the mean (seeded: the same records give the same interval);
    - otherwise Student's t.
    """
    n = len(values)
    if n == 0:
        return None
    m, sd = mean_std(values)
    if n == 1 or sd == 0.0:
        lo, hi = wilson_interval(goals, trials)
        return MeanInterval(m, sd, lo, hi, "wilson over the trials")
    if n < BOOTSTRAP_BELOW:
        res = stats.bootstrap(
            (np.asarray(values, dtype=float),),
            np.mean,
            confidence_level=0.95,
            n_resamples=BOOTSTRAP_RESAMPLES,
            method="percentile",
            rng=np.random.default_rng(BOOTSTRAP_SEED),
        )
        ci = res.confidence_interval
        return MeanInterval(m, sd, float(ci.low), float(ci.high), "bootstrap (percentile)")
    half = float(stats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
    return MeanInterval(m, sd, m - half, m + half, "student-t")


@dataclass(frozen=True, slots=True)
class Table1Row:
    condition: str
    role: str | None
    opponent: str | None
    unit: str  # "participant" or "run"
    rates: tuple[float, ...]  # one per unit
    goals: int
    trials: int
    interval: MeanInterval | None
    paper: PaperValue | None

    def to_json(self) -> dict[str, object]:
        iv = self.interval

        def pct(v: float | None) -> float | None:
            return None if v is None else round(100 * v, 4)

        return {
            "condition": self.condition,
            "role": self.role,
            "opponent": self.opponent,
            "unit": self.unit,
            "n": len(self.rates),
            "goals": self.goals,
            "trials": self.trials,
            "mean_pct": pct(iv.mean if iv else None),
            "sd_pct": pct(iv.sd if iv and len(self.rates) > 1 else None),
            "ci95_pct": None if iv is None else [pct(iv.low), pct(iv.high)],
            "ci_method": None if iv is None else iv.method,
            "rates": [round(r, 6) for r in self.rates],
            "paper": None
            if self.paper is None
            else {
                "label": self.paper.label,
                "goals": self.paper.goals,
                "trials": self.paper.trials,
                "mean_pct": self.paper.mean_pct,
                "sd_pct": self.paper.sd_pct,
            },
        }


def by_condition(runs: Sequence[Run]) -> dict[str, list[Run]]:
    out: dict[str, list[Run]] = {}
    for r in runs:
        out.setdefault(r.condition, []).append(r)
    return dict(sorted(out.items()))


def table1_row(condition: str, runs: Sequence[Run]) -> Table1Row:
    """One condition's row: per person when people are strikers, else per run."""
    role, opponent = runs[0].role, runs[0].opponent
    if role == "striker":
        people: dict[str, list[str]] = {}
        for r in runs:
            people.setdefault(r.participant, []).extend(r.outcomes)
        rates = tuple(sum(o == "goal" for o in v) / len(v) for _, v in sorted(people.items()))
        unit = "participant"
    else:
        rates = tuple(r.rate for r in runs)
        unit = "run"
    goals = sum(r.goals for r in runs)
    trials = sum(len(r.outcomes) for r in runs)
    return Table1Row(
        condition,
        role,
        opponent,
        unit,
        rates,
        goals,
        trials,
        mean_interval(rates, goals, trials),
        paper_value(condition, role, opponent),
    )


@dataclass(frozen=True, slots=True)
class BlockPoint:
    block: int  # 0-based: trials 5k+1 .. 5k+5 of the run
    rates: tuple[float, ...]  # one per run that reached this block
    interval: MeanInterval | None


def block_points(runs: Sequence[Run], block: int = BLOCK_SIZE) -> list[BlockPoint]:
    """Figure 7: each run's success in blocks of ``block`` trials, averaged over the runs."""
    longest = max((len(r.outcomes) for r in runs), default=0)
    out = []
    for k in range(math.ceil(longest / block)):
        chunks = [r.outcomes[k * block : (k + 1) * block] for r in runs]
        chunks = [c for c in chunks if c]
        rates = tuple(sum(o == "goal" for o in c) / len(c) for c in chunks)
        goals = sum(sum(o == "goal" for o in c) for c in chunks)
        trials = sum(len(c) for c in chunks)
        out.append(BlockPoint(k, rates, mean_interval(rates, goals, trials)))
    return out


def stored_d_star(
    conn: sqlite3.Connection, match_id: str, trial: int, kick_time_s: float | None
) -> tuple[tuple[float, float], ...] | None:
    """A stored trial's d* every 0.1 s up to the kick, as tournament/paper.py samples it.

    Reads the packed trace (``arena_core.packed_trace``: zlib of a JSON header, a NUL,
    float64 rows, NaN for an undefined d*) for its two columns only, without turning
    every row into Python lists. None when the trial kept no trace.
    """
    row = conn.execute(
        "SELECT trace_gz FROM trials WHERE match_id = ? AND idx = ?", (match_id, trial)
    ).fetchone()
    if row is None or row[0] is None:
        return None
    text, _, data = zlib.decompress(row[0]).partition(b"\0")
    head = json.loads(text)
    cols = head["columns"]
    rows = np.frombuffer(data, dtype="<f8").reshape(int(head["rows"]), len(cols))
    ts = rows[:, cols.index("t")].tolist()
    ds = [None if d != d else d for d in rows[:, cols.index("d_star")].tolist()]
    return d_star_series(ts, ds, D_STAR_EVERY_S, kick_time_s)
