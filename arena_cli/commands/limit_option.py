"""``arena serve --limit NAME=VALUE``: any numeric limit of ``ServerSettings`` from the shell.

docs/server.md ("Security and limits") names each limit by its ``ServerSettings``
field; this option sets one, so a study's operator changes a limit without writing a
program. Applied after ``--lan``, so it overrides the preset's figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

from arena_cli.errors import UsageError
from server.settings import ServerSettings

# Numeric fields that are not limits, or that have an option of their own.
NOT_LIMITS = frozenset({"grace_s", "exhibition_trials"})


def numeric_fields() -> dict[str, type]:
    """The numeric ``ServerSettings`` fields, by name, with the type of their default."""
    out: dict[str, type] = {}
    for f in dataclasses.fields(ServerSettings):
        kind = type(f.default)
        if kind in (int, float) and f.name not in NOT_LIMITS:
            out[f.name] = kind
    return out


def add_limit_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--limit",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a limit of docs/server.md 'Security and limits' by its ServerSettings "
        "name, e.g. --limit max_waiting_matches=16 (repeatable)",
    )


def parse_limits(items: list[str]) -> dict[str, int | float]:
    """``["name=value", ...]`` checked against the fields: finite, not negative, typed."""
    fields = numeric_fields()
    out: dict[str, int | float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"--limit wants NAME=VALUE, got {item!r}")
        kind = fields.get(name)
        if kind is None:
            raise UsageError(
                f"--limit: no limit named {name!r}; known: {', '.join(sorted(fields))}"
            )
        try:
            value: int | float = int(text) if kind is int else float(text)
        except ValueError:
            want = "a whole number" if kind is int else "a number"
            raise UsageError(f"--limit {name}: {want}, got {text!r}") from None
        if not math.isfinite(value) or value < 0:
            raise UsageError(f"--limit {name}: must be finite and >= 0, got {text!r}")
        out[name] = value
    return out


def apply_limits(args: argparse.Namespace, settings: ServerSettings) -> ServerSettings:
    return dataclasses.replace(settings, **parse_limits(args.limit))  # type: ignore[arg-type]
