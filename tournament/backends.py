"""One backend for a whole command: ``arena report`` and ``arena experiment`` on Ray too.

``arena report`` plays a tournament per experiment and ``arena experiment learning``
one tournament; each goes through ``tournament.runner.run_tournament``, which plays
its sets on local processes or on Ray (``backend="ray"``). ``backend_session`` opens
the backend once for the command: with Ray it starts (or joins, with ``address``)
Ray before the first tournament and shuts it down after the last, so a report of
ten experiments pays for one start, not ten, and a cluster that cannot be reached
is one line before anything plays. The sets and records do not depend on the
backend (a set is a function of its seed and its agents; the runner stores them
under the same keys), so a lab runs the long jobs on its cluster and reads the
same report.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from tournament.plan import BackendError
from tournament.ray_start import start_ray
from tournament.runner import BACKENDS


@contextmanager
def backend_session(backend: str, address: str | None, workers: int) -> Iterator[None]:
    """Hold ``backend`` open for the tournaments run inside; BackendError (one line) if
    it cannot run here. ``address``: a Ray cluster (``ray``), else Ray on this machine
    with ``workers`` CPUs. Ray already started by the caller is used and left running."""
    if backend not in BACKENDS:
        raise BackendError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    if address is not None and backend != "ray":
        raise BackendError("--address needs --backend ray")
    if backend != "ray":
        yield
        return
    if not start_ray(address, workers):
        yield
        return
    import ray

    try:
        yield
    finally:
        ray.shutdown()
