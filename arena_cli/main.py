"""The ``arena`` command.

Each subcommand lives in a module of its own that defines
``register(subparsers) -> None``; it adds its parser and sets ``func`` (a
callable taking the parsed namespace and returning an exit status). A bad
argument, an unknown agent or an invalid config ends with a one-line
``arena: error: ...`` on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

from arena_cli.errors import UsageError, missing_extra

COMMAND_MODULES = (
    "arena_cli.commands.play",
    "arena_cli.commands.bench",
    "arena_cli.commands.serve",
    "arena_cli.commands.agent",
    "arena_cli.commands.learn",
    "arena_cli.commands.tournament",
    "arena_cli.commands.report",
    "arena_cli.commands.experiment",
    "arena_cli.commands.view",
    "arena_cli.commands.teleop",
    "arena_cli.commands.export",
    "arena_cli.commands.study",
)


# Subcommands whose optional dependency is missing here, with the line that says so.
MISSING: dict[str, str] = {}


class Parser(argparse.ArgumentParser):
    """argparse, with errors on one line (``arena: error: ...``) and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"arena: error: {message}\n")


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser; given ``argv``, only the named subcommand's module is imported.

    A subcommand's module imports what it runs (scipy, uvicorn, matplotlib...), about a
    second or two in all: ``arena agent`` should not pay for ``arena report``. A module
    whose optional dependency is missing still gets a subcommand, which says which
    extra to install.
    """
    parser = Parser(
        prog="arena",
        description="Shaping Arena: Bayesian interaction shaping in a penalty shootout.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    chosen = argv[0] if argv else None
    names = [n for n in COMMAND_MODULES if n.rsplit(".", 1)[1] == chosen] or COMMAND_MODULES
    for name in names:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as e:
            line = missing_extra(e)
            if line is None:
                raise
            _register_missing(sub, name.rsplit(".", 1)[1], line)
            continue
        module.register(sub)
    return parser


def _register_missing(sub: argparse._SubParsersAction[Parser], command: str, line: str) -> None:
    sub.add_parser(command, help=f"(not installed: {line.split(':', 1)[0]})", add_help=False)
    MISSING[command] = line


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    if argv and argv[0] in MISSING:
        parser.error(f"{argv[0]}: {MISSING[argv[0]]}")
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
    except UsageError as e:
        parser.error(str(e))  # exits with status 2
    except ModuleNotFoundError as e:
        line = missing_extra(e)
        if line is None:
            raise
        parser.error(f"{args.command}: {line}")
    except KeyboardInterrupt:
        print("arena: interrupted", file=sys.stderr)
        return 130
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
