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
)


class UsageError(Exception):
    """A bad argument found after parsing: reported like argparse's own errors."""


class Parser(argparse.ArgumentParser):
    """argparse, with errors on one line (``arena: error: ...``) and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"arena: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="arena",
        description="Shaping Arena: Bayesian interaction shaping in a penalty shootout.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:
                continue  # a subcommand whose module is not written yet
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
    except UsageError as e:
        parser.error(str(e))  # exits with status 2
    except KeyboardInterrupt:
        print("arena: interrupted", file=sys.stderr)
        return 130
    return int(status or 0)


if __name__ == "__main__":
    # Run the imported module's main, so that ``arena_cli.main.UsageError`` raised by
    # the subcommands is the class caught here (not a second ``__main__`` copy).
    from arena_cli import main as cli

    sys.exit(cli.main())
