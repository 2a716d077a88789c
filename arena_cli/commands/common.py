"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from agents.base import Agent
from agents.registry import make_agent
from arena_cli.main import UsageError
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
