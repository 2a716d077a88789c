"""Starting or joining Ray, once, for ``arena tournament``, ``arena report`` and ``arena
experiment`` (``--backend ray``, ``--address``).

``ray.init(address=...)`` retries a cluster it cannot reach for minutes; a lab that
mistypes the head's address should hear so at once. So an explicit ``host:port`` (or
``ray://host:port``, Ray's client) is first opened as a TCP connection, for at most
``PROBE_TIMEOUT_S``; a refusal, a timeout or a name that does not resolve is one line
(``BackendError``) before anything plays. ``auto`` and ``local`` are Ray's own words and
go to Ray unprobed.
"""

from __future__ import annotations

import socket

from tournament.plan import BackendError

PROBE_TIMEOUT_S = 5.0
"""How long the head's address may take to accept a TCP connection (seconds)."""


def head_endpoint(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of an explicit Ray address; None for ``auto``/``local``.
    BackendError for an address with no port or a port that is not a number."""
    if address in ("auto", "local"):
        return None
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    host = host.strip("[]")  # [::1]:6379
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise BackendError(
            f"--address {address!r}: give the Ray head as HOST:PORT (say 10.0.0.1:6379), "
            "ray://HOST:PORT, or auto"
        )
    return host, int(port)


def probe_head(address: str, timeout_s: float = PROBE_TIMEOUT_S) -> None:
    """BackendError unless the Ray head at ``address`` accepts a TCP connection."""
    endpoint = head_endpoint(address)
    if endpoint is None:
        return
    try:
        with socket.create_connection(endpoint, timeout=timeout_s):
            pass
    except OSError as e:
        why = "timed out" if isinstance(e, TimeoutError) else (e.strerror or str(e))
        raise BackendError(
            f"cannot reach the Ray head at {address}: {why} "
            "(is `ray start --head` running there, and the port open?)"
        ) from None


def start_ray(address: str | None, workers: int) -> bool:
    """Start Ray here (``workers`` CPUs) or join ``address``; False when Ray was already
    running (the caller then leaves it running). BackendError (one line) when Ray is
    missing, the head cannot be reached or Ray refuses to start."""
    try:
        import ray
    except ImportError:
        raise BackendError("the ray backend needs Ray: pip install 'shaping-arena[ray]'") from None
    if ray.is_initialized():
        return False
    try:
        if address:
            probe_head(address)
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError) as e:
        raise BackendError(f"cannot start or reach Ray: {str(e).splitlines()[0]}") from None
    return True
