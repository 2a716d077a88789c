"""Packed traces give back exactly ``Trace.to_json()``."""

from __future__ import annotations

import json

from arena_core.packed_trace import PACK_CHUNK_ROWS, pack_trace, trace_header, unpack_trace
from arena_core.trace import COLUMNS
from arena_core.trial import PenaltyTrial
from arena_core.types import Action, TrialConfig


def test_pack_round_trip_across_chunks_with_undefined_d_star() -> None:
    trial = PenaltyTrial(TrialConfig(), seed=3)
    # more rows than one conversion chunk, so the chunk seams are crossed
    for k in range(PACK_CHUNK_ROWS + 40):
        trial.step(Action(1.0, 0.1 * (k % 3), 0.0, kick=k == 200), Action(dy=-0.4))
        if trial.done:
            break
    trace = trial.trace
    trace.annotations.append((5, "striker", {"aim": 0.3}))
    i = COLUMNS.index("d_star")
    last = trace.rows[-1]
    trace.flat.extend((*last[:i], None, *last[i + 1 :]))  # an undefined d*, stored as NaN
    assert len(trace.rows) > PACK_CHUNK_ROWS
    want = json.loads(json.dumps(trace.to_json()))
    assert want["rows"][-1][i] is None and isinstance(want["rows"][-1][0], int)
    assert unpack_trace(pack_trace(trace)) == want


def test_empty_trace_and_header_counts_rows() -> None:
    trace = PenaltyTrial(TrialConfig(), seed=1).trace
    assert unpack_trace(pack_trace(trace))["rows"] == []
    head = trace_header(trace)
    assert head["rows"] == 0 and head["columns"] == trace.to_json()["columns"]
