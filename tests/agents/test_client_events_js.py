"""The browser reads server messages with the client core's event names.

web/static/js/client_events.js is generated from agents/client_core.py
(``python -m agents.client_core``); game.js names its cases by it. These fail when the
core's names change and the generated file, or game.js, was not brought along.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path
from typing import get_args

import pytest

from agents.client_core import (
    BROWSER_MODULE,
    CLIENT_EVENTS,
    EVENT_CLASSES,
    ClientCore,
    browser_module,
    main,
)
from arena_core.protocol import EventKind

GAME_JS = Path(BROWSER_MODULE).parent / "game.js"


def test_the_checked_in_module_is_the_generated_one() -> None:
    assert BROWSER_MODULE.read_text(encoding="utf-8") == browser_module()
    assert main(["--check"]) == 0


def test_game_js_names_only_events_the_core_has() -> None:
    used = set(re.findall(r"CLIENT_EVENT\.([A-Z_]+)", GAME_JS.read_text(encoding="utf-8")))
    names = {n.upper() for n in CLIENT_EVENTS}
    assert used and used <= names, used - names
    # the events a page plays by, each handled by name
    wanted = {"JOINED", "ACT", "STATE", "TRIAL_STARTED", "OUTCOME", "RECORDED", "MATCH_OVER"}
    assert wanted <= used


def test_the_core_names_each_event_once() -> None:
    assert [c.name for c in EVENT_CLASSES] == list(CLIENT_EVENTS)
    assert len(set(CLIENT_EVENTS)) == len(CLIENT_EVENTS) == 14


def _sample_messages() -> list[dict[str, object]]:
    """One message of each type and of each event kind, and a few the core cannot read."""
    out: list[dict[str, object]] = [
        {"type": "event", "kind": k, "trial": 0, "tick": 0, "t": 0.0, "detail": {}}
        for k in get_args(EventKind)
    ]
    pong = {"type": "pong", "id": 1, "client_time": None, "server_time": 1.0, "tick": 0}
    error = {"type": "error", "code": "invalid", "message": "x", "ref": None}
    note = {"type": "annotation", "trial": 0, "tick": 0, "role": "keeper", "data": {}}
    return [*out, pong, error, note, {"type": "telemetry"}, {"x": 1}]


@pytest.mark.skipif(shutil.which("node") is None, reason="no Node.js to run the module")
def test_the_browser_and_the_core_give_each_message_the_same_event() -> None:
    messages = _sample_messages()
    python = [ClientCore().receive_value(m)[0].name for m in messages]
    script = (
        f"import {{ clientEventOf }} from {json.dumps(BROWSER_MODULE.as_uri())};\n"
        f"console.log(JSON.stringify({json.dumps(messages)}.map(clientEventOf)));\n"
    )
    done = subprocess.run(
        ["node", "--input-type=module", "-e", script],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert json.loads(done.stdout) == python
