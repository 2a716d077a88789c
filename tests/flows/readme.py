"""The numbered examples, read from README.md and docs/examples.md, so tests run what people paste.

docs/examples.md holds every example, grouped by flow; the README shows one of each flow with
the same number, and a number in both files must be the same example (its commands, and its
prose but for where its links point).

``readme_example(n)`` gives example ``n``'s shell commands: the lines of its
indented code block (backslash continuations joined), or else the backticked
spans of its text that are commands (they start with ``arena``, ``.venv/bin/``,
``curl``, ``make``, ``taskset`` or ``source``). A test runs those strings,
substituting only what the README writes as a placeholder (``m_XXXX``, ``T``,
the port of a server it started), so a README that drifts from the code fails.
``tests/flows/test_readme.py`` checks that every numbered example is run by a test.
"""

from __future__ import annotations

import re
import shlex
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
EXAMPLES = REPO / "docs" / "examples.md"
_LINK = re.compile(r"\]\([^)]*\)")
_ITEM = re.compile(r"^(\s*)(\d+)\. (.*)$")
_COMMAND_START = ("arena ", ".venv/bin/", "curl ", "make ", "taskset ", "source ")


@dataclass(frozen=True)
class Example:
    number: int
    text: str  # the item's prose, one line
    commands: tuple[str, ...]


@cache
def examples() -> dict[int, Example]:
    out = examples_of(EXAMPLES)
    for number, ex in examples_of(README).items():
        full = out.get(number)
        if full is not None and (
            full.commands != ex.commands or _LINK.sub("]", full.text) != _LINK.sub("]", ex.text)
        ):
            raise ValueError(f"README.md's example {number} is not docs/examples.md's")
        out.setdefault(number, ex)
    return out


def examples_of(path: Path) -> dict[int, Example]:
    lines = path.read_text().splitlines()
    out: dict[int, Example] = {}
    i = 0
    while i < len(lines):
        m = _ITEM.match(lines[i])
        if m is None or _in_fence(lines, i):
            i += 1
            continue
        indent, number, first = len(m.group(1)), int(m.group(2)), m.group(3)
        prose, block = [first], []
        j = i + 1
        while j < len(lines):
            line = lines[j]
            if _ITEM.match(line) or line.startswith("#"):
                break
            if not line.strip():
                nxt = next((x for x in lines[j + 1 :] if x.strip()), "")
                if not nxt.startswith(" " * (indent + 1)) or _ITEM.match(nxt):
                    break
            elif _leading(line) >= indent + 7:  # an indented code block inside the item
                block.append(line.strip())
            else:
                prose.append(line.strip())
            j += 1
        text = " ".join(prose)
        commands = _join_continuations(block) if block else _inline_commands(text)
        if number in out:
            raise ValueError(f"{path.name} numbers example {number} twice")
        out[number] = Example(number, text, tuple(commands))
        i = j
    return out


def readme_example(n: int) -> list[str]:
    """The shell commands of README example ``n`` (KeyError if the README has none)."""
    ex = examples().get(n)
    if ex is None:
        raise KeyError(f"README.md and docs/examples.md have no numbered example {n}")
    return list(ex.commands)


def readme_text(n: int) -> str:
    """The prose of README example ``n``, one line (for the examples that are clicks)."""
    ex = examples().get(n)
    if ex is None:
        raise KeyError(f"README.md and docs/examples.md have no numbered example {n}")
    return ex.text


def readme_emphasis(n: int) -> list[str]:
    """The ``*emphasised*`` words of example ``n``: the buttons and links it tells people to use."""
    return re.findall(r"(?<!\*)\*([^*]+)\*(?!\*)", readme_text(n))


def readme_argv(n: int, index: int = 0, subs: dict[str, str] | None = None) -> list[str]:
    """Command ``index`` of example ``n`` as argv, each ``subs`` key replaced by its value.

    ``arena`` and ``.venv/bin/arena`` become ``python -m arena_cli.main`` in the
    interpreter running the tests, ``.venv/bin/python`` that interpreter, so no
    PATH or checkout layout is assumed.
    """
    text = readme_example(n)[index]
    for old, new in (subs or {}).items():
        text = text.replace(old, new)
    return local_argv(shlex.split(text))


def local_argv(argv: list[str]) -> list[str]:
    """``arena`` (first, or after ``taskset -c N``) and ``.venv/bin/python`` as the
    interpreter running the tests."""
    head = 3 if argv[:2] == ["taskset", "-c"] else 0
    out = [sys.executable if a == ".venv/bin/python" else a for a in argv]
    if len(out) > head and out[head] in ("arena", ".venv/bin/arena"):
        out[head : head + 1] = [sys.executable, "-m", "arena_cli.main"]
    return out


def _in_fence(lines: list[str], i: int) -> bool:
    return sum(1 for x in lines[:i] if x.lstrip().startswith("```")) % 2 == 1


def _leading(line: str) -> int:
    return len(line) - len(line.lstrip(" "))


def _join_continuations(block: list[str]) -> list[str]:
    """One command per line, but a trailing backslash or an open quote goes on to the next."""
    out: list[str] = []
    pending = ""
    for line in block:
        if line.endswith("\\"):
            pending += line[:-1].rstrip() + " "
            continue
        pending += line
        if _quotes_open(pending):
            pending += " "
            continue
        out.append(pending)
        pending = ""
    if pending:
        out.append(pending.rstrip())
    return out


def _quotes_open(text: str) -> bool:
    try:
        shlex.split(text)
    except ValueError:
        return True
    return False


def _inline_commands(text: str) -> list[str]:
    return [s for s in re.findall(r"`([^`]+)`", text) if s.startswith(_COMMAND_START)]
