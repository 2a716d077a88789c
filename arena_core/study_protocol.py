"""A user study's protocol, read from a TOML file: conditions, blocks, groups, orders.

A study is data, not code (PsychoPy's conditions files, jsPsych's timelines): the
file names the conditions a participant plays (their role, the opponent agent and
its templates, the time limit), each condition's blocks (practice or data, the
number of trials, a break after), the consent and instruction texts, which
participants play which conditions (groups, by a pattern of their code) and in
which order (fixed, counterbalanced by code, or a balanced Latin square).
docs/study.md documents the format; ``studies/paper2013.toml`` is the paper's.

Pure: no I/O beyond reading the file. ``parse_protocol`` raises ``ProtocolError``
whose message names the file and the line of the fault. Agent names are checked
by the server (``server/study_sessions.py``): this layer knows no agents.
"""

from __future__ import annotations

import hashlib
import itertools
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

Order = Literal["fixed", "counterbalanced", "latin-square"]
ORDERS: tuple[Order, ...] = ("fixed", "counterbalanced", "latin-square")
ROLES = ("striker", "keeper")
NAME = re.compile(r"[a-z0-9][a-z0-9_\-]{0,63}")
DEFAULT_CODES = r"[A-Za-z0-9_\-]{1,64}"  # a participant code (never a name)
MAX_TRIALS = 1000
MAX_REPEAT = 100
MAX_TEXT = 20_000


class ProtocolError(ValueError):
    """A protocol file that cannot be used: ``source``, ``line`` and the reason."""

    def __init__(self, source: str, line: int | None, reason: str) -> None:
        where = f"{source}, line {line}" if line else source
        super().__init__(f"{where}: {reason}")
        self.source = source
        self.line = line
        self.reason = reason


@dataclass(frozen=True, slots=True)
class BlockPlan:
    """One block of a participant's plan: one match on the server (more after a resume)."""

    name: str
    condition: str
    role: str  # the person's role: "striker" or "keeper"
    opponent: str  # the in-process agent in the other seat
    templates: str | None  # the opponent's template file name (BIS), None: the default
    trials: int
    time_limit_s: float
    practice: bool  # played, never data
    instructions: str
    break_s: float | None  # a break after the block, None: none

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "condition": self.condition,
            "role": self.role,
            "opponent": self.opponent,
            "templates": self.templates,
            "trials": self.trials,
            "time_limit_s": self.time_limit_s,
            "practice": self.practice,
            "instructions": self.instructions,
            "break_s": self.break_s,
        }


@dataclass(frozen=True, slots=True)
class Condition:
    name: str
    role: str
    opponent: str
    templates: str | None
    blocks: tuple[BlockPlan, ...]  # in the file's order (practice ones where written)


@dataclass(frozen=True, slots=True)
class Group:
    name: str
    codes: str  # a regular expression the whole participant code matches
    conditions: tuple[str, ...]

    def takes(self, participant: str) -> bool:
        return re.fullmatch(self.codes, participant) is not None


@dataclass(frozen=True)
class StudyProtocol:
    source: str
    digest: str  # "sha256:" + hex of the file's bytes
    name: str
    title: str
    consent: str
    instructions: str
    order: Order
    participant_codes: str
    intermission_s: float | None
    conditions: tuple[Condition, ...]
    groups: tuple[Group, ...]
    lines: Mapping[tuple[Any, ...], int]

    def condition(self, name: str) -> Condition:
        return next(c for c in self.conditions if c.name == name)

    def line_of(self, *path: Any) -> int | None:
        """The file's line of a table or key, e.g. ``("condition", 0, "opponent")``."""
        return _line(self.lines, path)

    def check_code(self, participant: str) -> None:
        """ValueError with the reason if ``participant`` is not a code of this study."""
        if re.fullmatch(self.participant_codes, participant) is None:
            raise ValueError(
                f"participant code {participant!r} does not match {self.participant_codes!r}"
            )
        if self.groups and self.group_for(participant) is None:
            pats = ", ".join(f"{g.name}: {g.codes}" for g in self.groups)
            raise ValueError(f"participant code {participant!r} is in no group ({pats})")

    def group_for(self, participant: str) -> Group | None:
        return next((g for g in self.groups if g.takes(participant)), None)

    def order_for(self, participant: str) -> tuple[str, ...]:
        """The participant's conditions in the order they play them."""
        self.check_code(participant)
        group = self.group_for(participant)
        names = group.conditions if group else tuple(c.name for c in self.conditions)
        orders = orders_of(len(names), self.order)
        row = orders[participant_number(participant) % len(orders)]
        return tuple(names[i] for i in row)

    def plan_for(self, participant: str) -> list[BlockPlan]:
        """Every block the participant plays, in order: each condition's blocks together."""
        return [b for name in self.order_for(participant) for b in self.condition(name).blocks]

    def to_json(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "digest": self.digest,
            "name": self.name,
            "title": self.title,
            "consent": self.consent,
            "instructions": self.instructions,
            "order": self.order,
            "participant_codes": self.participant_codes,
            "groups": [
                {"name": g.name, "codes": g.codes, "conditions": list(g.conditions)}
                for g in self.groups
            ],
            "conditions": [
                {
                    "name": c.name,
                    "role": c.role,
                    "opponent": c.opponent,
                    "templates": c.templates,
                    "blocks": [b.to_json() for b in c.blocks],
                }
                for c in self.conditions
            ],
        }


# --- orders -------------------------------------------------------------------------------


def participant_number(participant: str) -> int:
    """The number that picks a participant's order: the code's last digits (P07 -> 7), or,
    for a code without digits, the first 8 bytes of its sha256 (stable across runs)."""
    digits = re.search(r"(\d+)\D*$", participant)
    if digits:
        return int(digits.group(1))
    return int.from_bytes(hashlib.sha256(participant.encode()).digest()[:8], "big")


def latin_square(n: int) -> list[tuple[int, ...]]:
    """A balanced Latin square (Williams): each condition first equally often, and each
    following each other equally often; 2n rows for odd n (the rows and their reverses)."""
    first = [0]
    lo, hi = 1, n - 1
    while len(first) < n:
        first.append(lo)
        lo += 1
        if len(first) < n:
            first.append(hi)
            hi -= 1
    rows = [tuple((x + r) % n for x in first) for r in range(n)]
    if n % 2:
        rows += [tuple(reversed(r)) for r in rows]
    return rows


def orders_of(n: int, order: Order) -> list[tuple[int, ...]]:
    """The orders participants are spread over; participant k plays row k mod len."""
    if order == "fixed" or n <= 1:
        return [tuple(range(n))]
    if order == "counterbalanced":
        return list(itertools.permutations(range(n)))  # lexicographic
    return latin_square(n)


# --- reading ------------------------------------------------------------------------------


def load_protocol(path: Path | str) -> StudyProtocol:
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise ProtocolError(str(p), None, f"cannot read the protocol: {e.strerror}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ProtocolError(str(p), None, f"not UTF-8 text ({e.reason})") from None
    return parse_protocol(text, str(p), data)


def parse_protocol(text: str, source: str, data: bytes | None = None) -> StudyProtocol:
    """The protocol in ``text`` (read from ``source``, which the errors name)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        found = re.search(r"\(at line (\d+), column \d+\)", str(e))
        reason = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(e))
        raise ProtocolError(source, int(found.group(1)) if found else None, reason) from None
    raw = text.encode("utf-8") if data is None else data
    return _Reader(source, _locate(text)).protocol(doc, "sha256:" + hashlib.sha256(raw).hexdigest())


class _Reader:
    def __init__(self, source: str, lines: dict[tuple[Any, ...], int]) -> None:
        self.source = source
        self.lines = lines

    def fail(self, path: tuple[Any, ...], reason: str) -> ProtocolError:
        return ProtocolError(self.source, _line(self.lines, path), reason)

    def keys(self, table: Any, path: tuple[Any, ...], allowed: set[str], what: str) -> None:
        if not isinstance(table, dict):
            raise self.fail(path, f"{what} must be a table")
        for key in table:
            if key not in allowed:
                known = ", ".join(sorted(allowed))
                raise self.fail((*path, key), f"unknown key {key!r} in {what} (known: {known})")

    def get(
        self, table: dict[str, Any], path: tuple[Any, ...], key: str, kind: str, what: str,
        default: Any = None, required: bool = False,
    ) -> Any:  # fmt: skip
        if key not in table:
            if required:
                raise self.fail(path, f"{what} needs {key!r}")
            return default
        v = table[key]
        at = (*path, key)
        if kind == "str":
            if not isinstance(v, str):
                raise self.fail(at, f"{what}: {key} must be a string, got {v!r}")
            if len(v) > MAX_TEXT:
                raise self.fail(at, f"{what}: {key} is longer than {MAX_TEXT} characters")
            return v
        if kind == "bool":
            if not isinstance(v, bool):
                raise self.fail(at, f"{what}: {key} must be true or false, got {v!r}")
            return v
        if kind == "int":
            if isinstance(v, bool) or not isinstance(v, int):
                raise self.fail(at, f"{what}: {key} must be a whole number, got {v!r}")
            return v
        if kind == "num":
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v:
                raise self.fail(at, f"{what}: {key} must be a number, got {v!r}")
            return float(v)
        raise AssertionError(kind)

    def name(self, table: dict[str, Any], path: tuple[Any, ...], what: str) -> str:
        n = self.get(table, path, "name", "str", what, required=True)
        if NAME.fullmatch(n) is None:
            raise self.fail(
                (*path, "name"),
                f"{what}: name {n!r} must be lower-case letters, digits, '-' or '_' "
                "(at most 64, starting with a letter or digit)",
            )
        return str(n)

    def in_range(
        self, v: float | None, path: tuple[Any, ...], what: str, lo: float, hi: float
    ) -> None:
        if v is not None and not lo <= v <= hi:
            raise self.fail(path, f"{what} must be in [{lo:g}, {hi:g}], got {v:g}")

    def protocol(self, doc: dict[str, Any], digest: str) -> StudyProtocol:
        self.keys(doc, (), {"study", "condition", "group"}, "the file")
        if "study" not in doc:
            raise self.fail((), "the file needs a [study] table")
        study = doc["study"]
        sp = ("study",)
        allowed = {"name", "title", "order", "consent", "instructions", "participant_codes"}
        self.keys(study, sp, allowed | {"intermission_s"}, "[study]")
        name = self.name(study, sp, "[study]")
        order = self.get(study, sp, "order", "str", "[study]", "fixed")
        if order not in ORDERS:
            raise self.fail((*sp, "order"), f"order must be one of {', '.join(ORDERS)}: {order!r}")
        codes = self.get(study, sp, "participant_codes", "str", "[study]", DEFAULT_CODES)
        self.regex(codes, (*sp, "participant_codes"))
        pause = self.get(study, sp, "intermission_s", "num", "[study]")
        self.in_range(pause, (*sp, "intermission_s"), "[study] intermission_s", 0.0, 30.0)
        raw_conditions = doc.get("condition")
        if not isinstance(raw_conditions, list) or not raw_conditions:
            raise self.fail(("condition",), "the file needs at least one [[condition]]")
        conditions = [self.condition(c, i) for i, c in enumerate(raw_conditions)]
        self.unique([c.name for c in conditions], "condition", "name", "condition")
        seen: set[str] = set()
        for i, c in enumerate(raw_conditions):
            for j, b in enumerate(c["block"]):
                repeat = b.get("repeat", 1)
                names = (
                    [b["name"]] if repeat == 1 else [f"{b['name']}-{k + 1}" for k in range(repeat)]
                )
                for name_ in names:
                    if name_ in seen:
                        raise self.fail(
                            ("condition", i, "block", j, "name"),
                            f"two blocks are named {name_!r}: block names are unique in a file",
                        )
                    seen.add(name_)
        groups = self.groups(doc.get("group", []), {c.name for c in conditions})
        return StudyProtocol(
            source=self.source,
            digest=digest,
            name=name,
            title=self.get(study, sp, "title", "str", "[study]", name),
            consent=self.get(study, sp, "consent", "str", "[study]", ""),
            instructions=self.get(study, sp, "instructions", "str", "[study]", ""),
            order=order,
            participant_codes=codes,
            intermission_s=pause,
            conditions=tuple(conditions),
            groups=tuple(groups),
            lines=dict(self.lines),
        )

    def regex(self, pattern: str, path: tuple[Any, ...]) -> None:
        try:
            re.compile(pattern)
        except re.error as e:
            raise self.fail(path, f"not a regular expression: {pattern!r} ({e})") from None

    def unique(self, names: list[str], table: str, key: str, what: str) -> None:
        for i, n in enumerate(names):
            if n in names[:i]:
                raise self.fail((table, i, key), f"two {what}s are named {n!r}")

    def condition(self, c: Any, i: int) -> Condition:
        path = ("condition", i)
        what = f"condition {i + 1}"
        allowed = {"name", "role", "opponent", "templates", "time_limit_s", "instructions"}
        self.keys(c, path, allowed | {"block"}, what)
        name = self.name(c, path, what)
        what = f"condition {name!r}"
        role = self.get(c, path, "role", "str", what, required=True)
        if role not in ROLES:
            raise self.fail((*path, "role"), f"{what}: role must be striker or keeper: {role!r}")
        opponent = self.get(c, path, "opponent", "str", what, required=True)
        if not opponent or len(opponent) > 64:
            raise self.fail((*path, "opponent"), f"{what}: opponent must name an agent")
        templates = self.get(c, path, "templates", "str", what)
        limit = self.get(c, path, "time_limit_s", "num", what, 60.0)
        self.in_range(limit, (*path, "time_limit_s"), f"{what}: time_limit_s", 1.0, 3600.0)
        text = self.get(c, path, "instructions", "str", what, "")
        raw_blocks = c.get("block")
        if not isinstance(raw_blocks, list) or not raw_blocks:
            raise self.fail(path, f"{what} needs at least one [[condition.block]]")
        blocks: list[BlockPlan] = []
        for j, b in enumerate(raw_blocks):
            blocks += self.block(
                b, (*path, "block", j), name, role, opponent, templates, limit, text
            )
        return Condition(name, role, opponent, templates, tuple(blocks))

    def block(
        self, b: Any, path: tuple[Any, ...], condition: str, role: str, opponent: str,
        templates: str | None, limit: float, text: str,
    ) -> list[BlockPlan]:  # fmt: skip
        what = f"a block of condition {condition!r}"
        allowed = {"name", "trials", "time_limit_s", "practice", "instructions", "break_s"}
        self.keys(b, path, allowed | {"repeat"}, what)
        name = self.name(b, path, what)
        what = f"block {name!r}"
        trials = self.get(b, path, "trials", "int", what, required=True)
        self.in_range(trials, (*path, "trials"), f"{what}: trials", 1, MAX_TRIALS)
        own_limit = self.get(b, path, "time_limit_s", "num", what, limit)
        self.in_range(own_limit, (*path, "time_limit_s"), f"{what}: time_limit_s", 1.0, 3600.0)
        brk = self.get(b, path, "break_s", "num", what)
        self.in_range(brk, (*path, "break_s"), f"{what}: break_s", 0.0, 3600.0)
        repeat = self.get(b, path, "repeat", "int", what, 1)
        self.in_range(repeat, (*path, "repeat"), f"{what}: repeat", 1, MAX_REPEAT)
        practice = self.get(b, path, "practice", "bool", what, False)
        own_text = self.get(b, path, "instructions", "str", what, text)
        names = [name] if repeat == 1 else [f"{name}-{k}" for k in range(1, repeat + 1)]
        return [
            BlockPlan(
                n,
                condition,
                role,
                opponent,
                templates,
                trials,
                own_limit,
                practice,
                own_text,
                brk or None,
            )
            for n in names
        ]

    def groups(self, raw: Any, conditions: set[str]) -> list[Group]:
        if not isinstance(raw, list):
            raise self.fail(("group",), "group must be an array of tables: [[group]]")
        out = []
        for i, g in enumerate(raw):
            path = ("group", i)
            what = f"group {i + 1}"
            self.keys(g, path, {"name", "codes", "conditions"}, what)
            name = self.name(g, path, what)
            what = f"group {name!r}"
            codes = self.get(g, path, "codes", "str", what, required=True)
            self.regex(codes, (*path, "codes"))
            names = g.get("conditions")
            if (
                not isinstance(names, list)
                or not names
                or not all(isinstance(n, str) for n in names)
            ):
                raise self.fail((*path, "conditions"), f"{what}: conditions must list names")
            for n in names:
                if n not in conditions:
                    known = ", ".join(sorted(conditions))
                    raise self.fail(
                        (*path, "conditions"), f"{what}: no condition {n!r} (known: {known})"
                    )
            if len(set(names)) != len(names):
                raise self.fail((*path, "conditions"), f"{what} names a condition twice")
            out.append(Group(name, codes, tuple(names)))
        self.unique([g.name for g in out], "group", "name", "group")
        return out


# --- where a key is written -------------------------------------------------------------------

_ARRAY_HEADER = re.compile(r"^\[\[\s*([A-Za-z0-9_.\-]+)\s*\]\]")
_HEADER = re.compile(r"^\[\s*([A-Za-z0-9_.\-]+)\s*\]")
_KEY = re.compile(r"^([A-Za-z0-9_\-]+)\s*=\s*(.*)$")


def _locate(text: str) -> dict[tuple[Any, ...], int]:
    """Line numbers of tables and keys: ``("condition", 1, "block", 0, "trials") -> 23``.

    tomllib gives values without positions; this reads the plain forms a protocol
    uses (headers, ``key = value``, multi-line strings skipped). A key written some
    other way (dotted, inline tables) is found at its table's line instead.
    """
    where: dict[tuple[Any, ...], int] = {}
    counts: dict[tuple[Any, ...], int] = {}
    current: tuple[Any, ...] = ()
    quote: str | None = None
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if quote is not None:
            if quote in line:
                quote = None
            continue
        if not line or line.startswith("#"):
            continue
        if m := _ARRAY_HEADER.match(line):
            parts = m.group(1).split(".")
            path: tuple[Any, ...] = ()
            for p in parts[:-1]:
                path = (*path, p, max(0, counts.get((*path, p), 1) - 1))
            key = (*path, parts[-1])
            index = counts.get(key, 0)
            counts[key] = index + 1
            current = (*key, index)
            where.setdefault(key, n)
            where[current] = n
        elif m := _HEADER.match(line):
            current = tuple(m.group(1).split("."))
            where[current] = n
        elif m := _KEY.match(line):
            where[(*current, m.group(1))] = n
            rest = m.group(2)
            for q in ('"""', "'''"):
                if rest.startswith(q) and rest.count(q) == 1:
                    quote = q
    return where


def _line(lines: Mapping[tuple[Any, ...], int], path: tuple[Any, ...]) -> int | None:
    p = tuple(path)
    while p:
        if p in lines:
            return lines[p]
        p = p[:-1]
    return None
