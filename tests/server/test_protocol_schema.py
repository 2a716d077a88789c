"""docs/schema/ and web/static/js/protocol.js are generated from arena_core.protocol; this
fails when they disagree."""

from __future__ import annotations

import json
from pathlib import Path
from typing import get_args

from arena_core.protocol import FINAL_CLOSES, STICK_DEAD_ZONE, ClientMessage, ServerMessage
from arena_core.protocol_schema import (
    BROWSER_MODULE,
    CLIENT_MESSAGES,
    SCHEMA_DIR,
    SERVER_MESSAGES,
    differences,
    generated,
    main,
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


def test_check_mode_fails_on_a_stale_browser_module(tmp_path: Path) -> None:
    out, js = tmp_path / "schema", tmp_path / "protocol.js"
    assert main(["--out", str(out), "--browser-out", str(js)]) == 0
    assert main(["--check", "--out", str(out), "--browser-out", str(js)]) == 0
    js.write_text(js.read_text().replace('"4001"', '"4002"'))
    assert main(["--check", "--out", str(out), "--browser-out", str(js)]) == 1


def test_browser_module_carries_the_protocols_codes() -> None:
    text = BROWSER_MODULE.read_text()
    for code, why in FINAL_CLOSES.items():
        assert f'"{code}": {json.dumps(why)}' in text
    assert f"export const STICK_DEAD_ZONE = {STICK_DEAD_ZONE};" in text
    assert '"MATCH_END": "match_end"' in text and '"WELCOME": "welcome"' in text
