"""``arena serve --lan`` and the other access flags: who may reach the server, and how.

``--lan`` is the preset for a study on a lab network: bind every address, an
admin token (``--admin-token``, else ``ARENA_ADMIN_TOKEN``, else made up and
printed), a Host allow-list of this
machine's names and addresses, and per-address connection limits. Without it
the server binds 127.0.0.1 and accepts only loopback Host names.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import ipaddress
import os
import resource
import secrets
import socket

from arena_cli.errors import UsageError
from server.settings import LOOPBACK_HOSTS, ServerSettings

LAN_TCP_PER_ADDRESS = 128
LAN_SPECTATORS_PER_ADDRESS = 16
FILE_LIMIT = 65536
TOKEN_ENV = "ARENA_ADMIN_TOKEN"


def add_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--lan",
        action="store_true",
        help="serve a lab network: bind 0.0.0.0, admin token (printed if not given), "
        "Host allow-list, per-address limits (docs/server.md, 'Security and limits')",
    )
    p.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="HOST",
        help="a Host name clients may use besides this machine's own ('*': any)",
    )
    p.add_argument(
        "--max-per-address",
        type=int,
        metavar="N",
        help=f"open TCP connections per client address (default: none; --lan: "
        f"{LAN_TCP_PER_ADDRESS})",
    )


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def primary_address() -> str | None:
    """The address this machine's default route leaves from: the one to give participants."""
    with contextlib.suppress(OSError), socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("192.0.2.1", 9))  # no packet is sent: this only picks the route
        return str(s.getsockname()[0])
    return None


def machine_hosts() -> tuple[str, ...]:
    """This machine's names and addresses, as clients on the network may write them."""
    names = {socket.gethostname(), socket.getfqdn()} - {"localhost", ""}
    names |= {f"{n}.local" for n in list(names) if "." not in n}
    addresses: set[str] = set()
    for name in list(names):
        with contextlib.suppress(OSError):
            addresses |= {str(info[4][0]) for info in socket.getaddrinfo(name, None)}
    primary = primary_address()
    if primary is not None:
        addresses.add(primary)
    addresses = {f"[{a}]" if ":" in a else a for a in addresses}  # a Host header's IPv6
    return tuple(sorted(names | addresses))


def allowed_hosts(bind: str, extra: list[str], lan: bool) -> tuple[str, ...]:
    if "*" in extra:
        return ("*",)
    hosts = list(LOOPBACK_HOSTS)
    if lan or not is_loopback(bind):
        hosts += machine_hosts()
        if bind not in ("0.0.0.0", "::", ""):
            hosts.append(f"[{bind}]" if ":" in bind else bind)
    return tuple(dict.fromkeys(h.lower() for h in hosts + extra))


def raise_file_limit() -> None:
    """Up to 65536 open files (the hard limit allowing): sockets are files."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = FILE_LIMIT if hard == resource.RLIM_INFINITY else min(FILE_LIMIT, hard)
    if soft != resource.RLIM_INFINITY and soft < want:
        with contextlib.suppress(ValueError, OSError):
            resource.setrlimit(resource.RLIMIT_NOFILE, (want, hard))


def apply(args: argparse.Namespace, settings: ServerSettings) -> ServerSettings:
    """``settings`` with the access flags applied (and ``args.host`` set for --lan)."""
    lan = bool(getattr(args, "lan", False))
    if args.host is None:
        args.host = "0.0.0.0" if lan else "127.0.0.1"
    # the environment keeps the token off the command line (other users' `ps` shows it)
    token = settings.admin_token or os.environ.get(TOKEN_ENV) or None
    if lan and token is None:
        token = secrets.token_urlsafe(12)
    per_address = getattr(args, "max_per_address", None)
    if per_address is None:
        per_address = LAN_TCP_PER_ADDRESS if lan else 0
    if per_address < 0:
        raise UsageError(f"--max-per-address must be >= 0: {per_address}")
    raise_file_limit()
    return dataclasses.replace(
        settings,
        admin_token=token,
        allowed_hosts=allowed_hosts(args.host, list(getattr(args, "allow_host", [])), lan),
        max_tcp_per_address=per_address,
        max_spectators_per_address=(
            LAN_SPECTATORS_PER_ADDRESS if lan else settings.max_spectators_per_address
        ),
    )


def banner(settings: ServerSettings, host: str, port: int) -> list[str]:
    """Lines for the operator: where to log in, and with which token."""
    if settings.admin_token is None:
        return []
    shown = host
    if host in ("0.0.0.0", "::", ""):
        shown = primary_address() or socket.gethostname()
    return [
        f"  operator login: http://{shown}:{port}/operator.html   "
        f"admin token: {settings.admin_token}",
        f"  Host names allowed: {', '.join(settings.allowed_hosts)}",
    ]
