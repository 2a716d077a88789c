"""Playing one set, the unit of work, in whatever process runs it.

``play_batch`` is what a worker (a pool process or a Ray task) runs: it builds
fresh agents for each set by name, so nothing but the small ``SetTask`` and
``SetRecord`` crosses a process boundary. An agent that raises stops its batch:
the batch returns the sets it finished and a ``SetFailure`` naming the agent,
the set and the message, so the runner stores what was played and reports one
line instead of a traceback from a worker.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from agents.base import Agent
from agents.bis.templates import TemplateError, Templates, load_file
from agents.registry import make_agent
from arena_core.geometry import FieldGeometry
from arena_core.rollout import PlayedTrial, iter_set
from arena_core.tick import needs_of, trial_config
from arena_core.types import Action, Observation, Outcome, Role, TrialConfig
from tournament.plan import SetTask


def config_for(striker: Agent, keeper: Agent, base: TrialConfig | None = None) -> TrialConfig:
    """The trial config for a pairing: exact sensing for the side whose agent needs it
    (its ``seat_needs``, read as the server reads it: ``arena_core.tick``)."""
    return trial_config(needs_of(striker), needs_of(keeper), base)


def set_config(
    task: SetTask, striker: Agent, keeper: Agent, base: TrialConfig | None = None
) -> TrialConfig:
    """The trial config of a set: the pairing's sensing and the tournament's time limit."""
    return trial_config(needs_of(striker), needs_of(keeper), base, time_limit_s=task.time_limit_s)


class AgentCrash(Exception):
    """An agent raised: the message names the role, the agent and the trial."""


def _reason(e: BaseException) -> str:
    first = str(e).splitlines()[0] if str(e) else ""
    return f"{type(e).__name__}: {first}" if first else type(e).__name__


class GuardedAgent(Agent):
    """An agent whose exceptions become ``AgentCrash`` naming it.

    The core and the client only see an exception; this wrapper is where we
    still know which of the two agents raised and in which trial.
    """

    def __init__(self, agent: Agent, label: str, role: Role) -> None:
        super().__init__()
        self.agent = agent
        self.roles = agent.roles
        self.seat_needs = needs_of(agent)
        self.label = label
        self.role = role
        self.name = agent.name
        self.trial: int | None = None

    def _crash(self, e: Exception) -> AgentCrash:
        where = "" if self.trial is None else f" in trial {self.trial}"
        return AgentCrash(f"{self.role.value} {self.label!r} crashed{where}: {_reason(e)}")

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        try:
            self.agent.reset(geometry, role, seed)
        except Exception as e:
            raise self._crash(e) from e

    def start_trial(self, index: int) -> None:
        self.trial = index
        try:
            self.agent.start_trial(index)
        except Exception as e:
            raise self._crash(e) from e

    def act(self, obs: Observation) -> Action:
        try:
            return self.agent.act(obs)
        except Exception as e:
            raise self._crash(e) from e

    def end_trial(self, outcome: Outcome) -> None:
        try:
            self.agent.end_trial(outcome)
        except Exception as e:
            raise self._crash(e) from e

    def annotation(self) -> dict[str, object] | None:
        try:
            return self.agent.annotation()
        except Exception as e:
            raise self._crash(e) from e


_TEMPLATES: dict[tuple[str, str | None], Templates] = {}


def templates_for(task: SetTask) -> Templates | None:
    """The set's ``--templates`` file, read once per process; its digest must not have changed."""
    if task.templates is None:
        return None
    key = (task.templates, task.templates_sha256)
    if key not in _TEMPLATES:
        try:
            f = load_file(task.templates)
        except TemplateError as e:
            raise AgentCrash(f"striker {task.striker!r}: {e}") from e
        if task.templates_sha256 is not None and f.digest != task.templates_sha256:
            raise AgentCrash(
                f"{task.templates} changed since the tournament began "
                f"(sha256 {f.digest}, not {task.templates_sha256})"
            )
        _TEMPLATES[key] = f.templates
    return _TEMPLATES[key]


def guarded(name: str, role: Role, templates: Templates | None = None) -> GuardedAgent:
    """A fresh agent of the registry for one set, guarded; building it counts as its crash.

    ``templates``: for an agent that plays from templates (BIS), these instead of the shipped.
    """
    try:
        agent = make_agent(name, role, templates, policies=True)
    except Exception as e:
        raise AgentCrash(f"{role.value} {name!r} could not be built: {_reason(e)}") from e
    return GuardedAgent(agent, name, role)


@dataclass(frozen=True, slots=True)
class SetFailure:
    """Why a set could not be played (plain data: it crosses process boundaries)."""

    pairing: int
    striker: str
    keeper: str
    set_index: int
    seed: int
    reason: str

    @classmethod
    def of(cls, task: SetTask, e: BaseException, plain: bool = False) -> SetFailure:
        """``plain``: the exception's message is a sentence for the user already."""
        reason = str(e) if plain or isinstance(e, AgentCrash) else _reason(e)
        return cls(task.pairing, task.striker, task.keeper, task.set_index, task.seed, reason)

    def line(self) -> str:
        return (
            f"set {self.set_index} of {self.striker} vs {self.keeper} (seed {self.seed}): "
            f"{self.reason}"
        )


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


def record_of(
    task: SetTask, played: Iterable[PlayedTrial], elapsed_s: Callable[[], float]
) -> SetRecord:
    """A set's record from its played trials (taken one at a time, so that a scalar set
    holds one trace at once); ``elapsed_s`` is read once they are all played."""
    outcomes: list[str] = []
    results: list[dict[str, object]] = []
    series: list[tuple[tuple[float, float], ...]] = []
    for p in played:
        r = p.result
        outcomes.append(r.outcome.value)
        results.append(r.to_json())
        if task.d_star_every_s is not None:
            tr = p.trace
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
        elapsed_s(),
    )


def play_set(task: SetTask, base: TrialConfig | None = None) -> SetRecord:
    """Play one set in this process; an agent that raises gives ``AgentCrash``."""
    start = time.perf_counter()
    striker = guarded(task.striker, Role.STRIKER, templates_for(task))
    keeper = guarded(task.keeper, Role.KEEPER)
    cfg = set_config(task, striker.agent, keeper.agent, base)
    played = iter_set(striker, keeper, task.trials, task.seed, cfg, keep_annotations=False)
    return record_of(task, played, lambda: time.perf_counter() - start)


@dataclass(frozen=True, slots=True)
class BatchResult:
    """The sets a batch finished, and why it stopped early if it did."""

    records: list[SetRecord] = field(default_factory=list)
    failure: SetFailure | None = None


def play_batch(tasks: list[SetTask]) -> BatchResult:
    done: list[SetRecord] = []
    for t in tasks:
        try:
            done.append(play_set(t))
        except Exception as e:  # one line for the user; the sets before it still count
            return BatchResult(done, SetFailure.of(t, e))
    return BatchResult(done)
