"""Playing whole sets in a batch: ``play_sets`` with batched and scalar players."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from arena_core.batch.batch_math import ACTION_WIDTH
from arena_core.batch.batch_trial import TrialBatch
from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.rollout import PlayedTrial, agent_seed, trial_seed
from arena_core.types import (
    Outcome,
    Role,
    TrialConfig,
    plain_annotation,
    sanitize_action,
)


class BatchPlayer(Protocol):
    """An agent that plays many trials of one set at once (``agents.batched``).

    ``start_trial(slot, index)`` is called in the set's trial order; ``act(obs, slots)``
    gets the (m, 13) observations of the slots it plays this tick and answers (m, 5)
    actions; ``end_trial(slot, outcome)`` as each trial ends (in the order they end).
    A player with a ``shared`` player (``agents.batched.PerSet``: one set's generator
    over an agent many sets share) does not act itself: the shared one acts once a
    tick for the slots of every set that shares it.
    """

    name: str

    def reset(self, geometry: FieldGeometry, role: Any, seed: int) -> None: ...
    def start_trial(self, slot: int, index: int) -> None: ...
    def act(self, obs: np.ndarray, slots: np.ndarray) -> np.ndarray: ...
    def end_trial(self, slot: int, outcome: Outcome) -> None: ...


def is_batched(player: object) -> bool:
    """Whether ``player`` plays many trials at once (it says so with ``batched = True``)."""
    return getattr(player, "batched", False) is True


@dataclass(slots=True)
class SetJob:
    """One set for ``play_sets``: two players (batched or scalar), trials, the set's seed.

    A set whose players are both batched plays up to the batch's size of its trials at
    once; with a scalar player, one trial at a time (its slot beside the others').
    """

    striker: Any
    keeper: Any
    trials: int
    seed: int
    played: list[PlayedTrial] | None = None  # PlayedTrial in trial order, once played
    _next: int = 0
    _running: dict[int, int] | None = None  # slot -> trial index

    @property
    def capacity(self) -> int:
        return 1 << 30 if is_batched(self.striker) and is_batched(self.keeper) else 1


def play_sets(
    jobs: Sequence[SetJob],
    slots: int = 64,
    config: TrialConfig | None = None,
    geometry: FieldGeometry = DEFAULT_GEOMETRY,
    keep_traces: bool = True,
    keep_annotations: bool = True,
) -> list[list[PlayedTrial]]:
    """Play every job's set in one batch of ``slots``; each set's ``PlayedTrial``s in
    trial order (the trace ``None`` with ``keep_traces=False``).

    Per set, as ``rollout.iter_set``: both players reset with the set's agent seeds,
    trial ``i`` has seed ``trial_seed(seed, i)``, ``start_trial`` in trial order (the
    striker first), ``end_trial`` as each trial ends. A scalar player acts on its
    ``Observation`` and its annotations go into the trace as ``play_tick`` records them
    (``keep_annotations``).
    """
    batch = TrialBatch(slots, config, geometry, keep_traces)
    owner: list[SetJob | None] = [None] * slots
    for job in jobs:
        if job.trials < 0:
            raise ValueError(f"a set has 0 or more trials, not {job.trials}")
        job.striker.reset(geometry, Role.STRIKER, agent_seed(job.seed, Role.STRIKER))
        job.keeper.reset(geometry, Role.KEEPER, agent_seed(job.seed, Role.KEEPER))
        job.played = [None] * job.trials  # type: ignore[list-item]
        job._next = 0
        job._running = {}
    sa = np.zeros((slots, ACTION_WIDTH))
    ka = np.zeros((slots, ACTION_WIDTH))

    def fill() -> None:
        free = batch.free_slots()
        for job in jobs:
            running = job._running
            assert running is not None
            while free and job._next < job.trials and len(running) < job.capacity:
                slot = free.pop(0)
                i = job._next
                job._next += 1
                batch.start(slot, trial_seed(job.seed, i), i)
                for p in (job.striker, job.keeper):
                    if is_batched(p):
                        p.start_trial(slot, i)
                    else:
                        p.start_trial(i)
                running[slot] = i
                owner[slot] = job

    shared_slots: dict[tuple[int, int], tuple[Any, int, list[int]]] = {}

    def act(job: SetJob, slot_list: list[int], obs: tuple[np.ndarray, np.ndarray]) -> None:
        arr = np.array(slot_list)
        notes: list[Any] = []
        for side, (p, out) in enumerate(((job.striker, sa), (job.keeper, ka))):
            if is_batched(p):
                shared = getattr(p, "shared", None)
                if shared is not None:  # acts once a tick for every set that shares it
                    group = shared_slots.setdefault((side, id(shared)), (shared, side, []))
                    group[2].extend(slot_list)
                    continue
                out[arr] = p.act(obs[side][arr], arr)
                continue
            for slot in slot_list:
                a = sanitize_action(p.act(batch.observation(slot, side)))
                out[slot] = (a[0], a[1], a[2], 1.0 if a[3] else 0.0, float(a[4]))
        if keep_annotations and job.capacity == 1:  # a scalar player's (batched ones have none)
            for slot in slot_list:
                for side, p in enumerate((job.striker, job.keeper)):
                    if is_batched(p):
                        continue
                    note = p.annotation()
                    if note is not None:
                        role = "striker" if side == 0 else "keeper"
                        tick = int(batch.tick[slot])
                        notes.append((slot, (tick, role, plain_annotation(note))))
            for slot, note in notes:
                batch.annotate(slot, [note])

    fill()
    while batch.active.any():
        obs = batch.observations()
        shared_slots.clear()
        for job in jobs:
            assert job._running is not None
            if job._running:
                act(job, list(job._running), obs)
        for shared, side, slot_list in shared_slots.values():
            arr = np.array(slot_list)
            (sa if side == 0 else ka)[arr] = shared.act(obs[side][arr], arr)
        for played in batch.step(sa, ka):
            job_ = owner[played.slot]
            assert job_ is not None and job_._running is not None and job_.played is not None
            i = job_._running.pop(played.slot)
            owner[played.slot] = None
            outcome = played.result.outcome
            for p in (job_.striker, job_.keeper):
                if is_batched(p):
                    p.end_trial(played.slot, outcome)
                else:
                    p.end_trial(outcome)
            job_.played[i] = PlayedTrial(played.result, played.trace)  # type: ignore[arg-type]
        fill()
    return [list(job.played or []) for job in jobs]
