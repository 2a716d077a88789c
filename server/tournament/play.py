"""Playing one set, the unit of work, in whatever process runs it.

``play_batch`` is what a worker (a pool process or a Ray task) runs: it builds
fresh agents for each set by name, so nothing but the small ``SetTask`` and
``SetRecord`` crosses a process boundary.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

from agents.base import Agent
from agents.registry import make_agent
from server.core.match import iter_set
from server.core.types import Role, SensingConfig, TrialConfig
from server.tournament.plan import SetTask


def wants_full_visibility(agent: object) -> bool:
    """An agent declares exact sensing with a class attribute ``wants_full_visibility = True``."""
    return bool(getattr(agent, "wants_full_visibility", False))


def config_for(striker: Agent, keeper: Agent, base: TrialConfig | None = None) -> TrialConfig:
    """The trial config for a pairing: full visibility for the side whose agent asks for it."""
    cfg = base or TrialConfig()
    if wants_full_visibility(striker):
        cfg = dataclasses.replace(cfg, striker_sensing=SensingConfig(full_visibility=True))
    if wants_full_visibility(keeper):
        cfg = dataclasses.replace(cfg, keeper_sensing=SensingConfig(full_visibility=True))
    return cfg


@dataclass(frozen=True, slots=True)
class SetRecord:
    """The result of one set, as stored: outcomes in trial order, per-trial results."""

    tournament: str
    pairing: int
    striker: str
    keeper: str
    set_index: int
    seed: int
    outcomes: tuple[str, ...]
    results: tuple[dict[str, object], ...]  # TrialResult.to_json() of each trial
    d_star: tuple[tuple[tuple[float, float], ...], ...] | None  # per trial: (t, d*) up to the kick
    elapsed_s: float

    @property
    def key(self) -> tuple[int, int, int]:
        return (self.pairing, self.set_index, self.seed)

    @property
    def trials(self) -> int:
        return len(self.outcomes)

    @property
    def goals(self) -> int:
        return sum(o == "goal" for o in self.outcomes)


def d_star_series(
    ts: list[float | int | bool | None],
    ds: list[float | int | bool | None],
    every_s: float,
    until_s: float | None,
) -> tuple[tuple[float, float], ...]:
    """d* every ``every_s`` seconds up to ``until_s`` (the kick); undefined ticks are dropped."""
    out: list[tuple[float, float]] = []
    next_t = 0.0
    for t, d in zip(ts, ds, strict=True):
        assert isinstance(t, float | int)
        if until_s is not None and t > until_s + 1e-9:
            break
        if t + 1e-9 < next_t:
            continue
        next_t += every_s
        if d is not None:
            out.append((round(float(t), 4), round(float(d), 4)))
    return tuple(out)


def play_set(task: SetTask, base: TrialConfig | None = None) -> SetRecord:
    start = time.perf_counter()
    striker = make_agent(task.striker, Role.STRIKER)
    keeper = make_agent(task.keeper, Role.KEEPER)
    cfg = config_for(striker, keeper, base)
    if task.time_limit_s is not None:
        cfg = dataclasses.replace(cfg, time_limit_s=task.time_limit_s)
    outcomes: list[str] = []
    results: list[dict[str, object]] = []
    series: list[tuple[tuple[float, float], ...]] = []
    for played in iter_set(striker, keeper, task.trials, task.seed, cfg, keep_annotations=False):
        r = played.result
        outcomes.append(r.outcome.value)
        results.append(r.to_json())
        if task.d_star_every_s is not None:
            tr = played.trace
            series.append(
                d_star_series(
                    tr.column("t"), tr.column("d_star"), task.d_star_every_s, r.kick_time_s
                )
            )
    return SetRecord(
        task.tournament,
        task.pairing,
        task.striker,
        task.keeper,
        task.set_index,
        task.seed,
        tuple(outcomes),
        tuple(results),
        tuple(series) if task.d_star_every_s is not None else None,
        time.perf_counter() - start,
    )


def play_batch(tasks: list[SetTask]) -> list[SetRecord]:
    return [play_set(t) for t in tasks]
