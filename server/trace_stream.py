"""A stored trace as JSON text in bounded pieces, for the trace and export routes.

``unpack_trace`` builds the whole trace as Python lists, and the answer was
then encoded in one call: a C call holds the GIL throughout, so a long trial's
trace (or one with large annotations) stalled every match's tick for tens of
milliseconds. Here nothing is built whole: the stored header's JSON text
(columns, events, annotations: written by ``arena_core.packed_trace.pack_trace``) is sent as it
is, and the rows are encoded 64 at a time, so the tick loop waits at most one
piece (tens of microseconds) for the thread that serves it. The text parses to
exactly ``unpack_trace(blob)``.
"""

from __future__ import annotations

import json
import math
import zlib
from collections.abc import Iterator
from typing import Any

import numpy as np

from arena_core.packed_trace import INT_COLUMNS

CHUNK_ROWS = 64
CHUNK_BYTES = 64 * 1024
_ROWS_KEY = b'],"rows":'  # ends the columns list, which holds no user data


def _finite(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj


def _pieces(text: bytes) -> Iterator[bytes]:
    for i in range(0, len(text), CHUNK_BYTES):
        yield text[i : i + CHUNK_BYTES]


def trace_json(blob: bytes) -> Iterator[bytes]:
    """The JSON of ``unpack_trace(blob)``, piece by piece."""
    raw = zlib.decompress(blob)
    header, _, data = raw.partition(b"\0")
    cut = header.find(_ROWS_KEY)
    if cut < 0:  # not the layout pack_trace writes: build it whole (old records)
        from arena_core.packed_trace import unpack_trace

        yield json.dumps(_finite(unpack_trace(blob)), separators=(",", ":")).encode()
        return
    start = cut + len(_ROWS_KEY)
    end = start
    while header[end : end + 1].isdigit():
        end += 1
    n, rest = int(header[start:end]), header[end:]
    if b"NaN" in rest or b"Infinity" in rest:  # an agent's annotation held one: null it
        tail = _finite(json.loads(b"{" + rest[1:]))
        rest = b"," + json.dumps(tail, separators=(",", ":")).encode()[1:]
    width = len(json.loads(header[: cut + 1] + b"}")["columns"])
    rows = np.frombuffer(data, dtype="<f8").reshape(n, width)
    yield header[: cut + 2] + b'"rows":['
    for i in range(0, n, CHUNK_ROWS):
        block = [
            [None if v != v else int(v) if j in INT_COLUMNS else v for j, v in enumerate(r)]
            for r in rows[i : i + CHUNK_ROWS].tolist()
        ]
        text = json.dumps(block, separators=(",", ":")).encode()[1:-1]
        yield (b"," + text) if i else text
    yield b"]"
    yield from _pieces(rest)
