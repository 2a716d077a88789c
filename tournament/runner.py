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
    stored once;
  - ``via`` (``--via URL``): every set a lockstep match on a running server,
    both agents playing from this process over the protocol
    (``tournament.via``).

By default (``batch=True``, ``arena tournament`` without ``--no-batch``) a worker
plays the sets of its batch whose agents both have a batched form together, in one
``arena_core.batch.TrialBatch`` (``tournament.batched_sets``); the records are the
scalar path's but for ``elapsed_s``. ``batch=False`` plays every set on its own.

An agent that raises ends the run: the sets finished by then are stored (in a
process pool, the batches already running finish and are stored too; Ray's
unfinished tasks are cancelled), nothing more is started, and ``SetFailed``
carries one line naming the agent, the set and the message.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Generator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

from tqdm import tqdm

from tournament.batched_sets import play_batch_batched
from tournament.plan import (
    BackendError,
    SetTask,
    TournamentSpec,
    batches,
    tasks_of,
    trial_batches,
)
from tournament.ray_start import start_ray
from tournament.sets import BatchResult, SetFailure, SetRecord, play_batch
from tournament.store import Records

BACKENDS = ("local", "ray")
RAY_RETRIES = 3


class SetFailed(RuntimeError):
    """A set could not be played (an agent crashed): one line; the finished sets are stored."""

    def __init__(self, failure: SetFailure, stored: int, total: int) -> None:
        super().__init__(f"{failure.line()} ({stored} of {total} sets stored)")
        self.failure = failure


@dataclass(frozen=True, slots=True)
class RunStats:
    played_sets: int
    skipped_sets: int
    stored_sets: int


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


Work = Callable[[list[SetTask]], BatchResult]


def _sequential(
    work: list[list[SetTask]], play: Work = play_batch
) -> Generator[BatchResult, None, None]:
    for batch in work:
        result = play(batch)
        yield result
        if result.failure is not None:
            return


def _process_pool(
    work: list[list[SetTask]], workers: int, play: Work = play_batch
) -> Generator[BatchResult, None, None]:
    with ProcessPoolExecutor(max_workers=workers) as pool:
        pending = {pool.submit(play, b) for b in work}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    if f.cancelled():
                        continue
                    result = f.result()
                    if result.failure is not None:
                        # Start nothing more; batches already running finish and are stored.
                        for other in pending:
                            other.cancel()
                    yield result
        finally:
            for f in pending:
                f.cancel()


def _ray(
    work: list[list[SetTask]], workers: int, address: str | None, play: Work = play_batch
) -> Generator[BatchResult, None, None]:
    started_here = start_ray(address, workers)
    import ray

    remote: Any = ray.remote(max_retries=RAY_RETRIES, retry_exceptions=True)(play)
    try:
        pending = [remote.remote(b) for b in work]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                result = ray.get(ref)
                yield result
                if result.failure is not None:
                    for other in pending:
                        ray.cancel(other)
                    return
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
    via: str | None = None,
    admin_token: str | None = None,
    batch: bool = True,
) -> RunStats:
    """Play the sets of ``spec`` not yet stored under ``name``; ``resume=False`` starts over.

    ``via``: the base URL of a running server to play every set through (lockstep
    matches, ``workers`` of them at a time). Raises ``SetFailed`` when a set could
    not be played, after storing every set that was.
    """
    if backend not in BACKENDS:
        raise BackendError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    if via is not None:
        if backend != "local":
            raise BackendError("--via plays through a server; it does not combine with ray")
        from tournament import via as through

        through.check_spec(spec)  # before anything is stored: a spec the server cannot play
        through.check_server(via, admin_token)
    records.begin(name, spec, fresh=not resume)
    done = records.done_keys(name)
    todo = [t for t in tasks_of(name, spec) if t.key not in done]
    total = len(tasks_of(name, spec))
    skipped = total - len(todo)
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
    failure: SetFailure | None = None

    def take(result: BatchResult) -> None:
        nonlocal stored, failure
        stored += records.store(result.records)
        bar.update(sum(r.trials for r in result.records))
        if on_batch is not None and result.records:
            on_batch(result.records)
        if failure is None:
            failure = result.failure

    with bar:
        if via is not None:
            through.play_all(todo, via, workers, take, admin_token)
        else:
            play: Work = play_batch_batched if batch else play_batch
            if backend == "ray":
                stream = _ray(batches(todo, workers), workers, address, play)
            elif workers > 1 and len(todo) > 1:
                stream = _process_pool(batches(todo, workers), workers, play)
            elif batch:
                # In this process: batches of a few hundred trials, stored as each ends.
                stream = _sequential(trial_batches(todo), play)
            else:
                # Scalar, in this process: store (and show) each set as it ends.
                stream = _sequential([[t] for t in todo])
            with contextlib.closing(stream):
                for result in stream:
                    take(result)
    if failure is not None:
        raise SetFailed(failure, skipped + stored, total)
    return RunStats(len(todo), skipped, stored)
