"""``--backend local|ray`` and ``--address``: where ``arena report`` and ``arena
experiment learning`` play their sets, as ``arena tournament`` does.

The sets and the records are the same whichever backend plays them
(``tournament/backends.py``). A backend that cannot run here (Ray missing, no
cluster at the address) raises ``BackendError`` when the session opens, before
anything plays; the commands end with that one line, status 2.
"""

from __future__ import annotations

import argparse
from contextlib import AbstractContextManager

from arena_cli.errors import UsageError
from tournament.backends import backend_session
from tournament.runner import BACKENDS


def add_backend_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", choices=BACKENDS, default="local", help="local (default) or ray")
    p.add_argument("--address", metavar="ADDR", help="Ray cluster address (with --backend ray)")


def backend_from(args: argparse.Namespace, workers: int) -> AbstractContextManager[None]:
    """The session of the backend ``args`` name, to hold open while the command plays."""
    if args.address and args.backend != "ray":
        raise UsageError("--address needs --backend ray")
    return backend_session(args.backend, args.address, workers)
