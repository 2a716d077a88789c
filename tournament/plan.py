"""What a tournament plays: its spec, its pairings, and the sets that are its unit of work.

A tournament is every striker against every keeper, each pairing in ``sets``
sets of ``trials`` trials. A set is never split: an agent learns across the
trials of a set, so one worker plays a whole set, from ``reset`` to the last
trial. Set ``i`` of every pairing has the seed ``set_seed(seed, i)``, so two
keepers meet the same striker under the same random streams (common random
numbers), and a set is a function of its seed and the two agents.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from agents.registry import make_agent
from arena_core.types import Role

SET_SEED_TAG = 0x5E7  # keeps set seeds apart from trial_seed's [set_seed, index] streams


class BackendError(RuntimeError):
    """The backend cannot run here (Ray missing, no cluster at the address): one line."""


def set_seed(seed: int, index: int) -> int:
    """Seed of set ``index`` of a tournament seeded ``seed``: SeedSequence([seed, 0x5E7, index])."""
    state = np.random.SeedSequence([seed, SET_SEED_TAG, index]).generate_state(1, np.uint32)
    return int(state[0])


class SpecError(ValueError):
    """A tournament spec that cannot be played: the message is one line for the user."""


@dataclass(frozen=True, slots=True)
class TournamentSpec:
    strikers: tuple[str, ...]
    keepers: tuple[str, ...]
    sets: int
    trials: int
    seed: int
    time_limit_s: float | None = None  # overrides TrialConfig.time_limit_s when set
    d_star_every_s: float | None = None  # keep d* series at this spacing (for the report)
    # --templates: the BIS strikers play from this file, which must keep this digest
    templates: str | None = None
    templates_sha256: str | None = None

    def validate(self) -> None:
        if not self.strikers or not self.keepers:
            raise SpecError("a tournament needs at least one striker and one keeper")
        for names, role in ((self.strikers, Role.STRIKER), (self.keepers, Role.KEEPER)):
            if len(set(names)) != len(names):
                raise SpecError(f"a {role.value} is named twice: {', '.join(names)}")
            for name in names:
                try:
                    make_agent(name, role, policies=True)
                except ValueError as e:
                    raise SpecError(str(e)) from None
                except Exception as e:  # a factory that fails: the agent's fault, one line
                    first = str(e).splitlines()[0] if str(e) else ""
                    raise SpecError(
                        f"{role.value} {name!r} could not be built: {type(e).__name__}: {first}"
                    ) from None
        if self.sets < 1 or self.trials < 1:
            raise SpecError("sets and trials must be >= 1")
        if self.seed < 0:
            raise SpecError("seed must be >= 0")
        if self.time_limit_s is not None and not (0 < self.time_limit_s <= 3600):
            raise SpecError("time_limit_s must be in (0, 3600]")
        if self.d_star_every_s is not None and not (0 < self.d_star_every_s <= 10):
            raise SpecError("d_star_every_s must be in (0, 10]")

    @property
    def pairings(self) -> list[tuple[str, str]]:
        return [(s, k) for s in self.strikers for k in self.keepers]

    @property
    def total_trials(self) -> int:
        return len(self.pairings) * self.sets * self.trials

    def to_json(self) -> dict[str, object]:
        d = asdict(self)
        d["strikers"] = list(self.strikers)
        d["keepers"] = list(self.keepers)
        if self.templates is None:  # so a spec without templates keeps its name and its records
            del d["templates"], d["templates_sha256"]
        return d

    @classmethod
    def from_json(cls, d: dict[str, object]) -> TournamentSpec:
        return spec_from_mapping(d, "stored spec")

    def default_name(self) -> str:
        """A name that is a function of the spec, so rerunning a command finds its records."""
        text = json.dumps(self.to_json(), sort_keys=True)
        return "t-" + hashlib.sha256(text.encode()).hexdigest()[:12]


@dataclass(frozen=True, slots=True)
class SetTask:
    """One set of one pairing: the unit of work handed to a worker."""

    tournament: str
    pairing: int
    striker: str
    keeper: str
    set_index: int
    seed: int
    trials: int
    time_limit_s: float | None
    d_star_every_s: float | None
    templates: str | None = None  # path of the BIS strikers' template file
    templates_sha256: str | None = None

    @property
    def key(self) -> tuple[int, int, int]:
        return (self.pairing, self.set_index, self.seed)


def tasks_of(name: str, spec: TournamentSpec) -> list[SetTask]:
    return [
        SetTask(
            name,
            p,
            s,
            k,
            i,
            set_seed(spec.seed, i),
            spec.trials,
            spec.time_limit_s,
            spec.d_star_every_s,
            spec.templates,
            spec.templates_sha256,
        )
        for p, (s, k) in enumerate(spec.pairings)
        for i in range(spec.sets)
    ]


def batches(tasks: list[SetTask], workers: int, per_worker: int = 4) -> list[list[SetTask]]:
    """Cut the work into about ``per_worker`` batches per worker, never splitting a set.

    Fewer, larger batches keep the per-task overhead (pickling, scheduling)
    small; several per worker still balance the load when sets differ in length.
    """
    if not tasks:
        return []
    size = max(1, math.ceil(len(tasks) / (max(1, workers) * per_worker)))
    return [tasks[i : i + size] for i in range(0, len(tasks), size)]


def trial_batches(tasks: list[SetTask], trials: int = 256) -> list[list[SetTask]]:
    """Cut the work, in order, into batches of at least ``trials`` trials (the last may
    have fewer), never splitting a set: the batches of one process that plays each in
    a ``TrialBatch`` (``tournament.batched_sets``), stored as each ends."""
    out: list[list[SetTask]] = []
    current: list[SetTask] = []
    count = 0
    for t in tasks:
        current.append(t)
        count += t.trials
        if count >= trials:
            out.append(current)
            current, count = [], 0
    if current:
        out.append(current)
    return out


def _names(value: object, key: str, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        items = [v.strip() for v in value.split(",")]
    elif isinstance(value, list) and all(isinstance(v, str) for v in value):
        items = [v.strip() for v in value]
    else:
        raise SpecError(
            f"{where}: {key!r} must be a list of agent names or a comma-separated string"
        )
    if not items or any(not v for v in items):
        raise SpecError(f"{where}: {key!r} has an empty agent name")
    return tuple(items)


def _int(d: dict[str, object], key: str, where: str, default: int | None = None) -> int:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int):
        raise SpecError(f"{where}: {key!r} must be a whole number")
    return v


def _opt_float(d: dict[str, object], key: str, where: str) -> float | None:
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise SpecError(f"{where}: {key!r} must be a number")
    return float(v)


def spec_from_mapping(d: dict[str, object], where: str) -> TournamentSpec:
    known = {"strikers", "keepers", "sets", "trials", "seed", "time_limit_s", "d_star_every_s"}
    known |= {"templates", "templates_sha256"}
    extra = sorted(set(d) - known - {"name"})
    if extra:
        raise SpecError(f"{where}: unknown key {extra[0]!r}; known: {', '.join(sorted(known))}")
    for key in ("strikers", "keepers"):
        if key not in d:
            raise SpecError(f"{where}: missing {key!r}")
    return TournamentSpec(
        strikers=_names(d["strikers"], "strikers", where),
        keepers=_names(d["keepers"], "keepers", where),
        sets=_int(d, "sets", where, 10),
        trials=_int(d, "trials", where, 25),
        seed=_int(d, "seed", where, 0),
        time_limit_s=_opt_float(d, "time_limit_s", where),
        d_star_every_s=_opt_float(d, "d_star_every_s", where),
        templates=_opt_str(d, "templates", where),
        templates_sha256=_opt_str(d, "templates_sha256", where),
    )


def _opt_str(d: dict[str, object], key: str, where: str) -> str | None:
    v = d.get(key)
    if v is not None and not isinstance(v, str):
        raise SpecError(f"{where}: {key!r} must be a string")
    return v


def load_config(path: str) -> tuple[TournamentSpec, str | None]:
    """Read a tournament from a TOML or JSON file; returns the spec and its optional name."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise SpecError(f"cannot read {path}: {e.strerror}") from None
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(raw)
        else:
            data = tomllib.loads(raw.decode("utf-8"))
    except (ValueError, UnicodeDecodeError) as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        kind = "JSON" if p.suffix.lower() == ".json" else "TOML"
        raise SpecError(f"{path}: not valid {kind}: {first}") from None
    if not isinstance(data, dict):
        raise SpecError(f"{path}: the top level must be a table of keys")
    name = data.get("name")
    if name is not None and not (isinstance(name, str) and name):
        raise SpecError(f"{path}: 'name' must be a non-empty string")
    return spec_from_mapping(data, path), name
