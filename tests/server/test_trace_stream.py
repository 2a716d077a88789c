"""The trace served in pieces parses to exactly what ``unpack_trace`` gives."""

from __future__ import annotations

import json

from arena_core.packed_trace import pack_trace, unpack_trace
from arena_core.trace import COLUMNS
from arena_core.trial import PenaltyTrial
from arena_core.types import Action, TrialConfig
from server.trace_stream import CHUNK_ROWS, trace_json


def _trace(ticks: int) -> PenaltyTrial:
    trial = PenaltyTrial(TrialConfig(), seed=5)
    for k in range(ticks):
        trial.step(Action(1.0, 0.1 * (k % 3), 0.0), Action(dy=-0.4))
        if trial.done:
            break
    return trial


def test_pieces_parse_to_the_unpacked_trace() -> None:
    trial = _trace(3 * CHUNK_ROWS + 7)  # pieces of 64 rows and a remainder
    trace = trial.trace
    trace.annotations.append((5, "striker", {"aim": 0.3, "text": "rows: [1, 2]"}))
    i = COLUMNS.index("d_star")
    last = trace.rows[-1]
    trace.flat.extend((*last[:i], None, *last[i + 1 :]))  # an undefined d*: null
    blob = pack_trace(trace)
    pieces = list(trace_json(blob))
    assert len(pieces) > 3  # not one piece
    assert max(len(p) for p in pieces) < 64 * 1024
    assert json.loads(b"".join(pieces)) == unpack_trace(blob)


def test_an_annotation_holding_nan_is_served_as_null() -> None:
    trace = _trace(10).trace
    trace.annotations.append((1, "striker", {"x": float("nan"), "ok": 1.5}))
    blob = pack_trace(trace)
    text = b"".join(trace_json(blob))
    served = json.loads(text)  # valid JSON (no NaN literal)
    assert b"NaN" not in text
    assert served["annotations"][-1]["data"] == {"x": None, "ok": 1.5}
    assert served["rows"] == unpack_trace(blob)["rows"]


def test_an_empty_trace() -> None:
    blob = pack_trace(PenaltyTrial(TrialConfig(), seed=1).trace)
    assert json.loads(b"".join(trace_json(blob))) == unpack_trace(blob)


def test_the_header_is_written_as_json_dumps_would() -> None:
    """``header_json`` dumps item by item (short GIL holds) to the very same text."""
    from arena_core.packed_trace import header_json, trace_header

    trial = PenaltyTrial(TrialConfig(), seed=5)
    for _ in range(400):  # walk at the ball and kick: kick (or kick_rejected) events
        trial.step(Action(1.0, 0.0, 0.0, kick=True), Action(dy=0.3))
        if trial.done:
            break
    trial.trace.annotations.extend(
        (k, "striker", {"k": k, "v": [1.5, None, {"s": "é"}]}) for k in range(50)
    )
    head = trace_header(trial.trace)
    assert head["events"] and len(head["annotations"]) == 50
    assert header_json(head) == json.dumps(head, separators=(",", ":")).encode()
