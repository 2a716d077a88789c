"""Demonstrations (section 3.2): recorded trials of a gamepad-controlled striker.

A demonstration q is {t_i, s_i (striker pose), s'_i (keeper pose), a_i (striker
inputs)}, i = 1..M, plus the trial's outcome and the success annotation. Poses
are true poses in the field frame of ``arena_core/geometry.py``; inputs are
``(dx, dy, dtheta, kick)`` as pressed, kick as 0 or 1.

Sources, all read the same way (``load_demonstrations``):
  - a core ``Trace`` or its ``to_json()`` document, as the server stores human
    trials (optionally with top-level ``outcome`` and ``successful`` keys, or
    wrapped as ``{"trace": ..., "outcome": ..., "successful": ...}``);
  - a file of such documents (a JSON list, or ``{"traces": [...]}``), a
    compact demonstration set (``{"format": FORMAT, ...}``, what ships in
    ``agents/data``), ``.json`` or ``.json.gz``;
  - a directory of such files;
  - the match server's SQLite file (``server/records.py``), read here
    (``sqlite_trials``, ``select``) in the format of ``arena_core/records_format.py``;
    ``agents/bis/server_trials.py`` reads a running server's REST API the same way.
Anything malformed raises ``DemonstrationError`` with one line naming the file.
"""

from __future__ import annotations

import gzip
import json
import sqlite3
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arena_core.records_format import (
    NO_TRACE,
    UNREADABLE,
    RecordsFormatError,
    StoredTrial,
    TrialFilter,
    read_trials,
)
from arena_core.trace import COLUMNS, Trace
from arena_core.types import Outcome

FORMAT = "shaping-arena-demonstrations"
FORMAT_VERSION = 1

_POSE_COLS = (
    "striker_x",
    "striker_y",
    "striker_theta",
    "keeper_x",
    "keeper_y",
    "keeper_theta",
)
_INPUT_COLS = (
    "striker_action_dx",
    "striker_action_dy",
    "striker_action_dtheta",
    "striker_action_kick",
)


class DemonstrationError(ValueError):
    """A demonstration source that cannot be read; the message is one line."""


@dataclass(frozen=True, slots=True)
class Demonstration:
    """One recorded trial. Arrays: ``times`` (M,), ``striker``/``keeper`` (M, 3)
    poses ``[x, y, theta]``, ``inputs`` (M, 4) ``[dx, dy, dtheta, kick]``."""

    times: np.ndarray
    striker: np.ndarray
    keeper: np.ndarray
    inputs: np.ndarray
    outcome: Outcome | None
    successful: bool
    source: str = ""

    def __post_init__(self) -> None:
        m = len(self.times)
        shapes = (self.striker.shape, self.keeper.shape, self.inputs.shape)
        if shapes != ((m, 3), (m, 3), (m, 4)):
            raise DemonstrationError(f"{self.source or 'demonstration'}: inconsistent array shapes")
        if m < 2:
            raise DemonstrationError(f"{self.source or 'demonstration'}: fewer than 2 rows")
        if not all(np.isfinite(a).all() for a in (self.times, self.striker, self.keeper)):
            raise DemonstrationError(f"{self.source or 'demonstration'}: non-finite pose or time")
        if np.any(np.diff(self.times) <= 0):
            raise DemonstrationError(f"{self.source or 'demonstration'}: times not increasing")

    @property
    def joint(self) -> np.ndarray:
        """(M, 6) joint states ``<s, s'>`` of section 3.1."""
        return np.hstack([self.striker, self.keeper])

    def until_kick(self) -> Demonstration:
        """The part the striker controls: up to and including the first kick press.

        After the kick the ball is on its way and the inputs say nothing about
        shaping, so learning uses only this part.
        """
        pressed = np.flatnonzero(self.inputs[:, 3] > 0.5)
        if len(pressed) == 0 or pressed[0] + 1 >= len(self.times):
            return self
        end = max(int(pressed[0]) + 1, 2)
        return Demonstration(
            self.times[:end],
            self.striker[:end],
            self.keeper[:end],
            self.inputs[:end],
            self.outcome,
            self.successful,
            self.source,
        )

    def to_json(self) -> dict[str, Any]:
        def r(a: np.ndarray) -> list[Any]:
            out: list[Any] = np.round(a, 4).tolist()
            return out

        return {
            "times": r(self.times),
            "striker": r(self.striker),
            "keeper": r(self.keeper),
            "inputs": r(self.inputs),
            "outcome": None if self.outcome is None else self.outcome.value,
            "successful": self.successful,
        }


def _outcome(value: object, where: str) -> Outcome | None:
    if value is None:
        return None
    try:
        return Outcome(str(value))
    except ValueError:
        raise DemonstrationError(f"{where}: unknown outcome {value!r}") from None


def from_trace_json(doc: dict[str, Any], where: str = "trace") -> Demonstration:
    """A demonstration from ``Trace.to_json()`` (optionally annotated, see the module doc)."""
    if "trace" in doc and isinstance(doc["trace"], dict):
        inner = dict(doc["trace"])
        for k in ("outcome", "successful"):
            if k in doc:
                inner[k] = doc[k]
        doc = inner
    try:
        columns = list(doc["columns"])
        rows = doc["rows"]
        idx = [columns.index(c) for c in (*("t",), *_POSE_COLS, *_INPUT_COLS)]
        table = np.array([[float(row[i] or 0.0) for i in idx] for row in rows], dtype=float)
    except (KeyError, ValueError, TypeError, IndexError) as e:
        raise DemonstrationError(
            f"{where}: not a trace document ({type(e).__name__}: {e})"
        ) from None
    if table.ndim != 2 or len(table) < 2:
        raise DemonstrationError(f"{where}: a trace needs at least 2 rows")
    outcome = _outcome(doc.get("outcome"), where)
    if outcome is None:
        for ev in doc.get("events", []):
            if isinstance(ev, dict) and ev.get("kind") == "outcome":
                detail = ev.get("detail") or {}
                outcome = _outcome(detail.get("outcome"), where)
    successful = doc.get("successful")
    if successful is None:
        successful = outcome is Outcome.GOAL
    return Demonstration(
        table[:, 0],
        table[:, 1:4],
        table[:, 4:7],
        table[:, 7:11],
        outcome,
        bool(successful),
        where,
    )


def from_trace(
    trace: Trace, outcome: Outcome | None, successful: bool | None = None
) -> Demonstration:
    """A demonstration from an in-process trace (the true-pose and striker-action columns)."""
    i = [COLUMNS.index(c) for c in ("t", *_POSE_COLS, *_INPUT_COLS)]
    table = np.array([[float(r[k] or 0.0) for k in i] for r in trace.rows], dtype=float)
    ok = outcome is Outcome.GOAL if successful is None else successful
    return Demonstration(
        table[:, 0], table[:, 1:4], table[:, 4:7], table[:, 7:11], outcome, ok, "trace"
    )


def _from_compact(d: dict[str, Any], where: str) -> Demonstration:
    try:
        return Demonstration(
            np.asarray(d["times"], dtype=float),
            np.asarray(d["striker"], dtype=float).reshape(-1, 3),
            np.asarray(d["keeper"], dtype=float).reshape(-1, 3),
            np.asarray(d["inputs"], dtype=float).reshape(-1, 4),
            _outcome(d.get("outcome"), where),
            bool(d["successful"]),
            where,
        )
    except (KeyError, ValueError, TypeError) as e:
        raise DemonstrationError(
            f"{where}: malformed demonstration ({type(e).__name__}: {e})"
        ) from None


def read_json_file(path: Path) -> Any:
    """JSON from ``.json`` or ``.json.gz``; one-line DemonstrationError naming the file."""
    try:
        if path.name.endswith(".gz"):
            with gzip.open(path, "rt", encoding="utf-8") as f:
                return json.load(f)
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, EOFError, UnicodeDecodeError, json.JSONDecodeError) as e:
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise DemonstrationError(f"{path}: cannot read demonstrations: {reason}") from None


def _from_document(doc: Any, where: str) -> list[Demonstration]:
    if isinstance(doc, list):
        return [d for i, item in enumerate(doc) for d in _from_document(item, f"{where}[{i}]")]
    if not isinstance(doc, dict):
        raise DemonstrationError(f"{where}: expected a JSON object or list")
    if doc.get("format") == FORMAT:
        if doc.get("version") != FORMAT_VERSION:
            raise DemonstrationError(
                f"{where}: demonstration format version {doc.get('version')!r}, "
                f"expected {FORMAT_VERSION}"
            )
        items = doc.get("demonstrations")
        if not isinstance(items, list):
            raise DemonstrationError(f"{where}: no 'demonstrations' list")
        return [_from_compact(d, f"{where}[{i}]") for i, d in enumerate(items)]
    if "traces" in doc and isinstance(doc["traces"], list):
        return _from_document(doc["traces"], where)
    return [from_trace_json(doc, where)]


def is_sqlite(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(16) == b"SQLite format 3\x00"
    except OSError:
        return False


def load_demonstrations(source: str | Path, successful_only: bool = True) -> list[Demonstration]:
    """Every demonstration in a file, a directory (``*.json``, ``*.json.gz``) or a database."""
    path = Path(source)
    if not path.exists():
        raise DemonstrationError(f"{path}: no such file or directory")
    if path.is_dir():
        files = sorted(
            p for p in path.iterdir() if p.name.endswith(".json") or p.name.endswith(".json.gz")
        )
        demos = [d for p in files for d in _from_document(read_json_file(p), str(p))]
    elif is_sqlite(path):
        flt = TrialFilter(include_unsuccessful=not successful_only)
        return select(sqlite_trials(path), flt, str(path)).kept
    else:
        demos = _from_document(read_json_file(path), str(path))
    return [d for d in demos if d.successful] if successful_only else demos


def demonstration_set_json(demos: Iterable[Demonstration], meta: dict[str, Any]) -> dict[str, Any]:
    """The compact, versioned demonstration-set document that ships in ``agents/data``."""
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        **meta,
        "demonstrations": [d.to_json() for d in demos],
    }


# --- the match server's records (arena_core/records_format.py) ----------------------------


@dataclass(slots=True)
class Selection:
    source: str
    read: int = 0
    kept: list[Demonstration] = field(default_factory=list)
    dropped: Counter[str] = field(default_factory=Counter)
    matches: set[str] = field(default_factory=set)

    def lines(self) -> list[str]:
        """What ``arena learn`` prints: trials read, kept, and each reason for dropping."""
        out = [
            f"read {self.read} trials of {len(self.matches)} matches from {self.source}",
            f"kept {len(self.kept)} as demonstrations",
        ]
        if self.dropped:
            out.append(f"dropped {sum(self.dropped.values())}:")
            out += [f"  {n} {why}" for why, n in self.dropped.most_common()]
        return out


def select(trials: Iterator[StoredTrial], flt: TrialFilter, source: str) -> Selection:
    """Read each trial's trace only when it passes the filter (a trace is 100-300 kB)."""
    sel = Selection(source)
    for t in trials:
        sel.read += 1
        sel.matches.add(t.match_id)
        why = flt.drop_reason(t)
        if why is None:
            doc = t.load_trace()
            if doc is None:
                why = NO_TRACE
            else:
                where = f"{source}: {t.match_id} trial {t.index}"
                try:
                    sel.kept.append(
                        from_trace_json(
                            {**doc, "outcome": t.outcome, "successful": t.successful}, where
                        )
                    )
                except DemonstrationError as e:
                    why = f"{UNREADABLE} ({e})"
        if why is not None:
            sel.dropped[why] += 1
    return sel


def sqlite_trials(path: Path) -> Iterator[StoredTrial]:
    """Trials of a database written by ``server/records.py`` (read-only; the server may run)."""
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    except sqlite3.Error as e:
        raise DemonstrationError(f"{path}: not a readable SQLite database: {e}") from None
    try:
        yield from read_trials(con, str(path))
    except RecordsFormatError as e:
        raise DemonstrationError(str(e)) from None
    except sqlite3.DatabaseError as e:
        raise DemonstrationError(f"{path}: not a readable SQLite database: {e}") from None
    finally:
        con.close()
