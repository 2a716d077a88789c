"""``arena serve``: the match server under uvicorn, with an exhibition match to watch."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import errno
import logging
import socket
import sys
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import urlsplit

from arena_cli.commands import lan
from arena_cli.commands.common import add_loop_option, loop_factory
from arena_cli.commands.limit_option import add_limit_option, apply_limits
from arena_cli.errors import UsageError
from server.settings import DEFAULT_DB, DEFAULT_STATIC, DEFAULT_STUDY, ServerSettings

if TYPE_CHECKING:
    import uvicorn

TRANSPORT_MAX_BYTES = 1024 * 1024  # frames above this are refused by the transport (1009)
WS_PING_INTERVAL_S = 20.0  # uvicorn pings each websocket; no pong in time: closed (1011)
WS_PING_TIMEOUT_S = 20.0
KEEP_ALIVE_S = 5  # an idle HTTP keep-alive connection is closed after this


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("serve", help="run the match server (REST, websockets, browser client)")
    p.add_argument("--host", help="address to bind (default: 127.0.0.1; with --lan: 0.0.0.0)")
    p.add_argument("--port", type=int, default=8000, help="port (default: 8000; 0: any free)")
    p.add_argument(
        "--db", type=Path, default=DEFAULT_DB, help=f"SQLite file (default: {DEFAULT_DB})"
    )
    p.add_argument(
        "--admin-token",
        metavar="T",
        help="admin token (or ARENA_ADMIN_TOKEN): 'Authorization: Bearer T' or the operator "
        "login for creating, ending, claiming, exports, demonstrations",
    )
    p.add_argument("--no-exhibition", action="store_true", help="no looping agent exhibition match")
    p.add_argument(
        "--lockstep-on-loop",
        action="store_true",
        help="play agents-only lockstep matches on the event loop, paced, not in a worker process",
    )
    p.add_argument("--exhibition-striker", metavar="AGENT", help="default: bis, else feint")
    p.add_argument("--exhibition-keeper", metavar="AGENT", default="hag", help="default: hag")
    p.add_argument("--grace", type=float, default=10.0, help="seat grace period, s (default: 10)")
    p.add_argument(
        "--allow-origin", action="append", default=[], metavar="ORIGIN", help="extra browser Origin"
    )
    p.add_argument("--static", type=Path, default=DEFAULT_STATIC, help="browser client directory")
    lan.add_options(p)
    add_limit_option(p)
    p.add_argument(
        "--viewer-url",
        metavar="URL",
        help="the 3D viewer's address (arena view), linked from the lobby",
    )
    p.add_argument(
        "--study",
        type=Path,
        metavar="FILE",
        default=DEFAULT_STUDY,
        help="the study protocol (TOML, docs/study.md) the study page and arena teleop --study "
        "follow (default: the paper's, studies/paper2013.toml)",
    )
    p.add_argument("--log-level", default="warning", choices=["debug", "info", "warning", "error"])
    add_loop_option(p)
    from arena_cli.commands.templates_option import add_templates_option

    add_templates_option(p, many=True)
    p.set_defaults(func=run)


def settings_from(args: argparse.Namespace) -> ServerSettings:
    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port must be in 0..65535: {args.port}")
    if not 0 < args.grace <= 3600:
        raise UsageError(f"--grace must be in (0, 3600] seconds: {args.grace}")
    if args.db.exists() and args.db.is_dir():
        raise UsageError(f"--db is a directory: {args.db}")
    from agents.registry import names
    from arena_cli.commands.templates_option import templates_from
    from server.templates_library import TemplateLibrary

    files = tuple(f for f in map(templates_from, args.templates) if f is not None)
    try:
        library = TemplateLibrary(files)
    except ValueError as e:
        raise UsageError(f"--templates: {e}") from None
    known = names()
    for name in (args.exhibition_striker, args.exhibition_keeper):
        if name is not None and name.partition(":")[0] not in known:
            raise UsageError(f"unknown agent {name!r}; known: {', '.join(known)}")
    viewer_url = getattr(args, "viewer_url", None)
    if viewer_url is not None:
        parts = urlsplit(viewer_url)
        if parts.scheme not in ("http", "https") or not parts.netloc:
            raise UsageError(f"--viewer-url must be http://host:port, got {viewer_url!r}")
    study = getattr(args, "study", None)
    if study is not None:
        from arena_core.study_protocol import ProtocolError
        from server.study_sessions import load_study

        try:
            protocol = load_study(study)
        except ProtocolError as e:
            raise UsageError(f"--study: {e}") from None
        for i, c in enumerate(protocol.conditions):  # the opponents' templates, by name
            try:
                library.resolve(c.opponent, c.templates)
            except ValueError as e:
                where = f"{protocol.source}, line {protocol.line_of('condition', i, 'templates')}"
                raise UsageError(f"--study: {where}: condition {c.name!r}: {e}") from None
    settings = ServerSettings(
        study_file=study,
        db_path=args.db,
        admin_token=args.admin_token,
        static_dir=args.static,
        grace_s=args.grace,
        allowed_origins=tuple(args.allow_origin),
        exhibition=not args.no_exhibition,
        lockstep_worker=not args.lockstep_on_loop,
        exhibition_striker=args.exhibition_striker,
        exhibition_keeper=args.exhibition_keeper,
        template_files=files,
        viewer_url=viewer_url,
    )
    settings = lan.apply(args, settings)  # --lan, --allow-host, --max-per-address
    return apply_limits(args, settings)  # --limit NAME=VALUE, over the preset


def uvicorn_config(app: object, log_level: str = "warning") -> uvicorn.Config:
    """uvicorn's settings, with the transport limits of the app's settings (server/transport.py)."""
    import uvicorn

    from server.transport import protocols

    state = getattr(app, "state", None)
    settings = getattr(state, "settings", None) or ServerSettings()
    http, ws = protocols(settings, getattr(state, "faults", None))
    return uvicorn.Config(
        app,  # type: ignore[arg-type]
        log_level=log_level,
        http=http,
        ws=ws,
        ws_max_size=TRANSPORT_MAX_BYTES,
        ws_per_message_deflate=False,
        ws_ping_interval=WS_PING_INTERVAL_S,
        ws_ping_timeout=WS_PING_TIMEOUT_S,
        timeout_keep_alive=KEEP_ALIVE_S,
        lifespan="on",
    )


def listen_socket(host: str, port: int) -> socket.socket:
    """The server's bound TCP socket, made so that every accepted connection has TCP_NODELAY.

    asyncio sets TCP_NODELAY on an accepted connection only when the socket's
    protocol says TCP (``IPPROTO_TCP``); a socket made with the default protocol 0
    left Nagle's algorithm on, and a frame written right after another waited for
    the client's delayed ACK: 40 ms on Linux, in the middle of a lockstep tick.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # inherited on Linux too
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    return sock


def run(args: argparse.Namespace) -> int:
    from server.app import create_app
    from server.shutdown import ArenaServer

    settings = settings_from(args)
    try:
        sock = listen_socket(args.host, args.port)
    except OSError as e:
        hint = (
            " (choose another with --port, or `make run PORT=8100`)"
            if e.errno == errno.EADDRINUSE
            else ""
        )
        raise UsageError(f"cannot listen on {args.host}:{args.port}: {e.strerror}{hint}") from None
    port = sock.getsockname()[1]
    app = create_app(settings)  # imports everything first, so the URL answers once printed
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    host = f"[{args.host}]" if ":" in args.host else args.host
    shown = "127.0.0.1" if args.host in ("0.0.0.0", "") else host
    url = f"http://{shown}:{port}/"
    print(f"Shaping Arena server on {url}  (records: {settings.db_path})", flush=True)
    if settings.exhibition:
        print(f"  open {url} to watch the exhibition match or play one", flush=True)
    print(f"  API docs: {url}docs   protocol: docs/protocol.md   stop: Ctrl-C", flush=True)
    for line in lan.banner(settings, args.host, port):
        print(line, flush=True)
    server = ArenaServer(uvicorn_config(app, args.log_level))  # match_end + 1001 on a stop
    factory = loop_factory(args.loop)
    with contextlib.suppress(KeyboardInterrupt), asyncio.Runner(loop_factory=factory) as runner:
        runner.run(server.serve(sockets=[sock]))
    sys.stdout.flush()
    return 0
