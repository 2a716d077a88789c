"""docs/schema/ is generated from server.protocol; this fails when they disagree."""

from __future__ import annotations

import json

from server.protocol_schema import SCHEMA_DIR, differences, generated


def test_checked_in_schema_matches_the_models() -> None:
    stale = differences()
    assert stale == [], f"run `python -m server.protocol_schema`; stale: {stale}"


def test_asyncapi_document_names_every_message() -> None:
    doc = json.loads((SCHEMA_DIR / "asyncapi.json").read_text())
    assert doc["asyncapi"].startswith("3.")
    names = set(doc["components"]["messages"])
    assert {"Join", "Input", "Welcome", "StateFrame", "ErrorMsg"} <= names
    for name in names:
        assert f"{name}.json" in generated()
    input_schema = json.loads((SCHEMA_DIR / "Input.json").read_text())
    dx = input_schema["$defs"]["ActionMsg"]["properties"]["dx"]
    assert (dx["minimum"], dx["maximum"]) == (-1.0, 1.0)
