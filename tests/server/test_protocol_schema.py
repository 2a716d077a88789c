"""docs/schema/ is generated from arena_core.protocol; this fails when they disagree."""

from __future__ import annotations

import json
from typing import get_args

from arena_core.protocol import ClientMessage, ServerMessage
from arena_core.protocol_schema import (
    CLIENT_MESSAGES,
    SCHEMA_DIR,
    SERVER_MESSAGES,
    differences,
    generated,
)


def test_checked_in_schema_matches_the_models() -> None:
    stale = differences()
    assert stale == [], f"run `python -m arena_core.protocol_schema`; stale: {stale}"


def test_asyncapi_document_names_every_message() -> None:
    doc = json.loads((SCHEMA_DIR / "asyncapi.json").read_text())
    assert doc["asyncapi"].startswith("3.")
    names = set(doc["components"]["messages"])
    # every message of the client and server unions is described
    union = {m.__name__ for m in CLIENT_MESSAGES + SERVER_MESSAGES}
    assert union == {
        arg.__name__
        for arg in get_args(get_args(ClientMessage)[0]) + get_args(get_args(ServerMessage)[0])
    }
    assert union <= names and "Leave" in names
    assert {"Join", "Input", "Welcome", "StateFrame", "ErrorMsg"} <= names
    for name in names:
        assert f"{name}.json" in generated()
    input_schema = json.loads((SCHEMA_DIR / "Input.json").read_text())
    dx = input_schema["$defs"]["ActionMsg"]["properties"]["dx"]
    assert (dx["minimum"], dx["maximum"]) == (-1.0, 1.0)
