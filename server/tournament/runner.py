"""Running a tournament: sets handed out in batches to local processes or to Ray.

``run_tournament`` registers the tournament in the records, skips every set
already stored under its name (so an interrupted run resumes), plays the rest
and stores each batch as it comes back. Results never depend on the backend or
the number of workers: a set is a function of its seed and its two agents, and
the JSON is built from the stored sets in (pairing, set) order.

Backends:
  - ``local`` with one worker: in this process, set after set;
  - ``local`` with N > 1 workers: a process pool (``concurrent.futures``);
  - ``ray``: one Ray task per batch, retried by Ray when it fails
    (``max_retries``); a retried batch's sets hit the UNIQUE key and are
    stored once.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

from tqdm import tqdm

from server.tournament.plan import SetTask, TournamentSpec, batches, tasks_of
from server.tournament.play import SetRecord, play_batch
from server.tournament.records import Records

BACKENDS = ("local", "ray")
RAY_RETRIES = 3


class BackendError(RuntimeError):
    """The backend cannot run here (Ray missing, no cluster at the address): one line."""


@dataclass(frozen=True, slots=True)
class RunStats:
    played_sets: int
    skipped_sets: int
    stored_sets: int


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def _sequential(work: list[list[SetTask]]) -> Iterator[list[SetRecord]]:
    for batch in work:
        yield play_batch(batch)


def _process_pool(work: list[list[SetTask]], workers: int) -> Iterator[list[SetRecord]]:
    with ProcessPoolExecutor(max_workers=workers) as pool:
        pending = {pool.submit(play_batch, b) for b in work}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                yield f.result()


def _ray(work: list[list[SetTask]], workers: int, address: str | None) -> Iterator[list[SetRecord]]:
    try:
        import ray
    except ImportError:
        raise BackendError("the ray backend needs Ray: pip install 'shaping-arena[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        try:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise BackendError(f"cannot start or reach Ray: {str(e).splitlines()[0]}") from None
    remote: Any = ray.remote(max_retries=RAY_RETRIES, retry_exceptions=True)(play_batch)
    try:
        pending = [remote.remote(b) for b in work]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        if started_here:
            ray.shutdown()


def run_tournament(
    name: str,
    spec: TournamentSpec,
    records: Records,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    resume: bool = True,
    progress: bool = True,
    on_batch: Callable[[list[SetRecord]], None] | None = None,
) -> RunStats:
    """Play the sets of ``spec`` not yet stored under ``name``; ``resume=False`` starts over."""
    if backend not in BACKENDS:
        raise BackendError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    records.begin(name, spec, fresh=not resume)
    done = records.done_keys(name)
    todo = [t for t in tasks_of(name, spec) if t.key not in done]
    skipped = len(tasks_of(name, spec)) - len(todo)
    if backend == "ray":
        stream = _ray(batches(todo, workers), workers, address)
    elif workers > 1 and len(todo) > 1:
        stream = _process_pool(batches(todo, workers), workers)
    else:
        # In this process a batch buys nothing: store (and show) each set as it ends.
        stream = _sequential([[t] for t in todo])
    bar = tqdm(
        total=spec.total_trials,
        initial=skipped * spec.trials,
        unit="trial",
        desc=name,
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
    )
    stored = 0
    with bar:
        for batch in stream:
            stored += records.store(batch)
            bar.update(sum(r.trials for r in batch))
            if on_batch is not None:
                on_batch(batch)
    return RunStats(len(todo), skipped, stored)
