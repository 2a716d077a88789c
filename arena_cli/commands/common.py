"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from arena_cli.errors import UsageError

if TYPE_CHECKING:
    from agents.base import Agent
    from arena_core.types import Role


def _int_at_least(text: str, low: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if v < low:
        raise argparse.ArgumentTypeError(f"must be >= {low}: {text!r}")
    return v


def non_negative_int(text: str) -> int:
    return _int_at_least(text, 0)


def positive_int(text: str) -> int:
    return _int_at_least(text, 1)


def agent_for(spec: str, role: Role) -> Agent:
    from agents.registry import make_agent  # every agent's modules: only when one is played

    try:
        return make_agent(spec, role, policies=True)
    except ValueError as e:
        raise UsageError(str(e)) from None


def write_json(path: str, data: Any) -> None:
    """Write ``data`` to ``path``, or to stdout for ``-``, in a stable key order."""
    text = json.dumps(data, indent=2, sort_keys=False) + "\n"
    if path == "-":
        sys.stdout.write(text)
        return
    try:
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)
    except OSError as e:
        raise UsageError(f"cannot write {path}: {e.strerror}") from None


LOOPS = ("auto", "uvloop", "asyncio")


def add_loop_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--loop",
        default="auto",
        choices=LOOPS,
        help="event loop: uvloop (the default when installed, 'auto') or asyncio's own",
    )


def loop_factory(name: str) -> Callable[[], asyncio.AbstractEventLoop]:
    """The event loop to run under: uvloop, when installed, unless ``asyncio`` is asked.

    uvloop's transports and callbacks cost a fraction of asyncio's pure-Python
    ones, which is most of a lockstep round trip (docs/server.md, "Measured figures").
    """
    if name != "asyncio":
        try:
            import uvloop
        except ImportError:
            if name == "uvloop":
                raise UsageError("--loop uvloop: uvloop is not installed") from None
        else:
            return uvloop.new_event_loop
    return asyncio.new_event_loop
