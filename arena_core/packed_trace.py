"""The stored form of a trace: zlib(JSON header, NUL, float64 rows).

``pack_trace`` is what the server's records writer stores for every trial;
``unpack_trace`` gives back exactly ``Trace.to_json()``. Both sit in the core so that
whoever reads a stored trial (the records, the MCAP export, ``arena learn`` reading
a server's database) shares one definition of the format.
"""

from __future__ import annotations

import json
import zlib
from typing import Any

import numpy as np

from arena_core.trace import COLUMNS, Trace

# Integer columns of a trace row; every other column is a float, d_star possibly None.
INT_COLUMNS = frozenset(
    i for i, c in enumerate(COLUMNS) if c == "tick" or c.endswith(("_kick", "_dive"))
)


# Rows converted per numpy call: one call holds the GIL throughout (it cannot be
# preempted), so the tick loop waits at most one chunk (64 rows, some tens of
# microseconds) for the writer.
PACK_CHUNK_ROWS = 64


def trace_header(trace: Trace) -> dict[str, Any]:
    """``trace.to_json()`` without its rows (which it would copy into 3 000 new lists)."""
    return {
        "columns": list(COLUMNS),
        "rows": trace.ticks,
        "events": [
            {"tick": e.tick, "t": e.t, "kind": e.kind, "detail": e.detail} for e in trace.events
        ],
        "annotations": [
            {"tick": k, "role": role, "data": data} for k, role, data in trace.annotations
        ],
    }


def header_json(head: dict[str, Any]) -> bytes:
    """``json.dumps(head)``, compact, with one call per event and annotation: one call holds
    the GIL throughout, and a trial's annotations (up to 1 MiB a seat) in one call held
    it, and every match's tick, for milliseconds at the trial's end."""

    def items(xs: list[Any]) -> str:
        return "[" + ",".join(json.dumps(x, separators=(",", ":")) for x in xs) + "]"

    cols = json.dumps(head["columns"], separators=(",", ":"))
    return (
        f'{{"columns":{cols},"rows":{head["rows"]},"events":{items(head["events"])},'
        f'"annotations":{items(head["annotations"])}}}'
    ).encode()


def pack_trace(trace: Trace) -> bytes:
    """A trace as zlib(JSON header, NUL, float64 rows): cheap to write from a thread.

    Turning 20 000 floats into JSON text holds the GIL for tens of milliseconds,
    which would stall the tick loop. numpy converts the row tuples (None, an
    undefined d*, becomes NaN) in chunks, so the GIL is free between them, and
    zlib releases it. ``unpack_trace`` gives back exactly ``trace.to_json()``.
    """
    text = header_json(trace_header(trace))
    flat = trace.flat
    n, width = trace.ticks, len(COLUMNS)
    out = np.empty(n * width, dtype="<f8")
    step = PACK_CHUNK_ROWS * width
    for i in range(0, n * width, step):
        out[i : i + step] = np.array(flat[i : i + step], dtype="<f8")
    return zlib.compress(text + b"\0" + out.tobytes(), 1)


def unpack_trace(blob: bytes) -> dict[str, Any]:
    raw = zlib.decompress(blob)
    text, _, data = raw.partition(b"\0")
    head: dict[str, Any] = json.loads(text)
    rows = np.frombuffer(data, dtype="<f8").reshape(int(head["rows"]), len(head["columns"]))
    out = []
    for r in rows.tolist():
        out.append(
            [
                None if v != v else int(v) if i in INT_COLUMNS else v  # v != v: NaN
                for i, v in enumerate(r)
            ]
        )
    head["rows"] = out
    return head
