"""``arena teleop``: drive a robot of a match with a gamepad (or the keyboard).

See docs/teleop.md for the mapping table, the config file and the keys.
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from collections.abc import Awaitable, Callable
from typing import TYPE_CHECKING

from arena_cli.commands.common import non_negative_int, positive_int
from arena_cli.errors import UsageError
from arena_core.types import Role

if TYPE_CHECKING:  # the client pulls in pygame, httpx and websockets: imported when run
    from teleop.config import TeleopConfig
    from teleop.pad import Pad


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "teleop",
        help="drive a robot of a match with a gamepad or the keyboard",
        description="Drive the striker or the keeper of a match with a gamepad (SDL's game "
        "controller layer, Xbox layout) or, with no pad, the keyboard of a small window. "
        "Trials played this way are stored as demonstrations; Y/X (keys Y/N) mark the last "
        "one successful or not.",
    )
    p.add_argument(
        "--role", choices=[r.value for r in Role], help="seat to play (not with --study)"
    )
    p.add_argument(
        "--study",
        action="store_true",
        help="play the participant's session of the study the server serves (docs/study.md): "
        "its blocks in order, the role each block says; --url is the server",
    )
    p.add_argument("--participant", metavar="CODE", help="the participant code (with --study)")
    p.add_argument(
        "--url",
        default="http://127.0.0.1:8000",
        help="the match (ws://HOST:PORT/ws/matches/ID or http://HOST:PORT/matches/ID), or "
        "just the server, to create a new match against an agent (default: %(default)s)",
    )
    p.add_argument("--token", help="the seat token (default: claim the open seat)")
    p.add_argument(
        "--pad", type=non_negative_int, help="game controller index (default: the first, or keys)"
    )
    p.add_argument("--config", metavar="FILE", help="mapping file (TOML, see docs/teleop.md)")
    p.add_argument(
        "--trials", type=positive_int, default=5, help="trials of a new match (default: 5)"
    )
    p.add_argument("--against", metavar="AGENT", help="the agent of a new match's other seat")
    p.add_argument(
        "--print-config", action="store_true", help="print the default mapping file and exit"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from teleop.config import DEFAULT_CONFIG, DEFAULT_TOML, ConfigError, load_config
    from teleop.pad_client import ClientOptions, TeleopClient, parse_match_url
    from teleop.status import StatusLine

    if args.print_config:
        sys.stdout.write(DEFAULT_TOML)
        return 0
    try:
        config = load_config(args.config) if args.config else DEFAULT_CONFIG
    except ConfigError as e:
        raise UsageError(str(e)) from None
    try:
        parse_match_url(args.url)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if args.study:
        return _run_study(args, config)
    if args.role is None:
        raise UsageError("the following arguments are required: --role (or --study --participant)")
    options = ClientOptions(
        role=Role(args.role),
        url=args.url,
        token=args.token,
        config=config,
        trials=args.trials,
        opponent=args.against,
    )
    return _with_pad(
        args, config, lambda pad, stop: TeleopClient(options, pad, StatusLine(), stop).run()
    )


def _with_pad(
    args: argparse.Namespace,
    config: TeleopConfig,
    client: Callable[[Pad, asyncio.Event], Awaitable[int]],
) -> int:
    """Open the pad, run ``client(pad, stop)`` until it returns, close the pad.

    Ctrl-C (or SIGTERM) sets ``stop``: the client closes its websocket normally and
    finishes the marks in flight, then the command returns.
    """
    from teleop.pad import PadError, open_pad

    try:
        pad = open_pad(args.pad, config.keyboard)
    except PadError as e:
        print(f"arena teleop: {e}", file=sys.stderr)
        return 1

    async def main() -> int:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        loop.add_signal_handler(signal.SIGINT, stop.set)
        loop.add_signal_handler(signal.SIGTERM, stop.set)
        return await client(pad, stop)

    try:
        return asyncio.run(main())
    finally:
        pad.close()


def _run_study(args: argparse.Namespace, config: TeleopConfig) -> int:
    from teleop.status import StatusLine
    from teleop.study_client import StudyClient, StudyOptions

    code = args.participant
    if not code or not all(c.isalnum() or c in "_-" for c in code) or len(code) > 64:
        raise UsageError("--study needs --participant CODE (letters, digits, '-', '_')")
    if args.token or args.role:
        raise UsageError("--study plays the seats its session hands out: no --role or --token")
    options = StudyOptions(url=args.url, participant=code, config=config)
    return _with_pad(
        args, config, lambda pad, stop: StudyClient(options, pad, StatusLine(), stop).run()
    )
