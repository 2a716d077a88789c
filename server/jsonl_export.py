"""A recorded match as JSON lines (``GET /api/matches/{id}/export``), beside ``mcap_export``.

One line per thing, in this order: the match (``{"kind": "match", "match", "study"}``),
each trial (``{"kind": "trial", "record", "trace"}``, the trace streamed from its packed
form in bounded pieces, ``null`` for a match that keeps results only), then each event
(``{"kind": "event", "event", "trial", "tick", "at", "detail"}``).
"""

from __future__ import annotations

import json
from collections.abc import Iterator

from arena_core.protocol import MatchInfo
from server.record_models import trial_records
from server.records import Records
from server.trace_stream import trace_json


def match_lines(records: Records, info: MatchInfo, match_id: str) -> Iterator[str | bytes]:
    """The export's pieces; the match's row is read now, the trials as they are sent."""
    row = records.match_row(match_id)
    study = None if row is None or row["study_json"] is None else json.loads(row["study_json"])

    def lines() -> Iterator[str | bytes]:
        yield _line({"kind": "match", "match": info.model_dump(mode="json"), "study": study})
        for rec in trial_records(records, match_id):
            trow = records.trial_row(match_id, rec.index)
            blob = None if trow is None else trow["trace_gz"]
            line = {"kind": "trial", "record": rec.model_dump(mode="json")}
            yield _line(line)[:-2] + ',"trace":'  # the line without its "}\n"
            if blob is None:
                yield "null"
            else:
                yield from trace_json(blob)
            yield "}\n"
        for ev in records.event_rows(match_id):
            yield _line(
                {
                    "kind": "event",
                    "event": ev["kind"],
                    "trial": ev["trial"],
                    "tick": ev["tick"],
                    "at": ev["at"],
                    "detail": json.loads(ev["detail_json"]),
                }
            )

    return lines()


def _line(obj: object) -> str:
    return json.dumps(obj, separators=(",", ":")) + "\n"
