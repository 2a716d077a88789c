"""Generate docs/schema/ and the browser's protocol module from ``arena_core.protocol``.

    python -m arena_core.protocol_schema          # write docs/schema/ and web/static/js/protocol.js
    python -m arena_core.protocol_schema --check  # exit 1 if a checked-in file differs

docs/schema/ holds a JSON Schema per message and an AsyncAPI 3 document;
web/static/js/protocol.js the message names, event kinds, error codes, close codes, the
table of final closes and the stick dead zone, so the browser reads the codes from the one
module the server and the Python clients read (viser generates its browser types the same
way). The files are generated, never edited by hand; tests/server/test_protocol_schema.py
fails when the models and the checked-in files disagree.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, get_args

from pydantic import BaseModel

from arena_core import protocol as p

ROOT = Path(__file__).resolve().parents[1]
SCHEMA_DIR = ROOT / "docs" / "schema"
BROWSER_MODULE = ROOT / "web" / "static" / "js" / "protocol.js"

CLIENT_MESSAGES: tuple[type[BaseModel], ...] = (
    p.Join,
    p.Input,
    p.ClientAnnotation,
    p.Ping,
    p.Leave,
    p.Concede,
)
SERVER_MESSAGES: tuple[type[BaseModel], ...] = (
    p.Welcome,
    p.ObservationFrame,
    p.StateFrame,
    p.EventMsg,
    p.AnnotationFrame,
    p.Pong,
    p.ErrorMsg,
)
REST_MODELS: tuple[type[BaseModel], ...] = (
    p.MatchCreate,
    p.MatchInfo,
    p.SeatToken,
    p.TrialRecord,
    p.AnnotationPatch,
    p.Demonstration,
    p.Health,
)
SUMMARIES = {
    "Join": "First message: join a seat (with its token) or watch.",
    "Input": "A player's control input for a tick.",
    "ClientAnnotation": "An agent's annotation (beliefs, tactic) for a tick.",
    "Ping": "Round-trip probe; answered by pong.",
    "Leave": "Give the seat up now (freed at once); the server then closes with 1000.",
    "Concede": "Give the trial in play up (before the kick): outcome 'conceded'.",
    "Welcome": "Answer to join: protocol version, match, geometry, seeds, snapshot.",
    "ObservationFrame": "A player's own observation at a tick (latest-wins).",
    "StateFrame": "The true state at a tick, for spectators (latest-wins).",
    "EventMsg": "Something that happened: trial start, kick, dive, outcome, seat events.",
    "AnnotationFrame": "An agent's annotation, forwarded to spectators.",
    "Pong": "Answer to ping.",
    "ErrorMsg": "A message was not taken; see docs/protocol.md for the codes.",
}


def schema_of(model: type[BaseModel]) -> dict[str, Any]:
    # Validation mode for what clients send, serialization mode for what they receive.
    inbound = (*CLIENT_MESSAGES, p.MatchCreate, p.AnnotationPatch)
    mode = "validation" if model in inbound else "serialization"
    return model.model_json_schema(mode=mode)  # type: ignore[arg-type]


def asyncapi() -> dict[str, Any]:
    def ref(m: type[BaseModel]) -> dict[str, str]:
        return {"$ref": f"#/components/messages/{m.__name__}"}

    messages = {
        m.__name__: {
            "name": m.__name__,
            "summary": SUMMARIES[m.__name__],
            "contentType": "application/json",
            "payload": {"$ref": f"./{m.__name__}.json"},
        }
        for m in CLIENT_MESSAGES + SERVER_MESSAGES
    }
    return {
        "asyncapi": "3.0.0",
        "info": {
            "title": "Shaping Arena match protocol",
            "version": str(p.PROTOCOL_VERSION),
            "description": "Websocket protocol of the Shaping Arena match server; "
            "see docs/protocol.md. Every message is a JSON object with a 'type'.",
        },
        "servers": {
            "local": {
                "host": "127.0.0.1:8000",
                "protocol": "ws",
                "description": "arena serve (default address)",
            }
        },
        "channels": {
            "match": {
                "address": "/ws/matches/{matchId}",
                "parameters": {"matchId": {"description": "a match id, m_..."}},
                "messages": {m.__name__: ref(m) for m in CLIENT_MESSAGES + SERVER_MESSAGES},
            }
        },
        "operations": {
            "sendToServer": {
                "action": "receive",
                "channel": {"$ref": "#/channels/match"},
                "summary": "What a client sends (the server receives).",
                "messages": [
                    {"$ref": f"#/channels/match/messages/{m.__name__}"} for m in CLIENT_MESSAGES
                ],
            },
            "sendToClient": {
                "action": "send",
                "channel": {"$ref": "#/channels/match"},
                "summary": "What the server sends.",
                "messages": [
                    {"$ref": f"#/channels/match/messages/{m.__name__}"} for m in SERVER_MESSAGES
                ],
            },
        },
        "components": {"messages": messages},
    }


def generated() -> dict[str, str]:
    """File name in docs/schema/ -> its text."""
    files = {
        f"{m.__name__}.json": _dump(schema_of(m))
        for m in CLIENT_MESSAGES + SERVER_MESSAGES + REST_MODELS
    }
    files["client_message.json"] = _dump(p.CLIENT_ADAPTER.json_schema(mode="validation"))
    files["server_message.json"] = _dump(p.SERVER_ADAPTER.json_schema(mode="serialization"))
    files["asyncapi.json"] = _dump(asyncapi())
    return files


def _dump(obj: object) -> str:
    return json.dumps(obj, indent=2, sort_keys=True) + "\n"


def _type_of(model: type[BaseModel]) -> str:
    (name,) = get_args(model.model_fields["type"].annotation)
    return str(name)


def _js_names(values: list[str]) -> dict[str, str]:
    return {v.upper(): v for v in values}


def browser_module() -> str:
    """web/static/js/protocol.js: the protocol's names and codes as frozen JS objects."""
    close_codes = {k: v for k, v in vars(p.CloseCode).items() if k.isupper()}
    consts: list[tuple[str, str, object]] = [
        ("PROTOCOL_VERSION", "", p.PROTOCOL_VERSION),
        ("CLIENT_MSG", "what a client sends: the `type` of each message", _js_names(
            [_type_of(m) for m in CLIENT_MESSAGES])),
        ("SERVER_MSG", "what the server sends", _js_names(
            [_type_of(m) for m in SERVER_MESSAGES])),
        ("EVENT", "the `kind` of an event message", _js_names(list(get_args(p.EventKind)))),
        ("ERROR", "the `code` of an error message", {e.name: e.value for e in p.ErrorCode}),
        ("CLOSE", "websocket close codes", close_codes),
        ("FINAL_CLOSES", "close codes after which joining again cannot help, and why",
            {str(k): v for k, v in p.FINAL_CLOSES.items()}),
        ("STICK_DEAD_ZONE", "a stick value with |v| <= it is noise", p.STICK_DEAD_ZONE),
        ("RECONNECT_BACKOFF", "the delays between attempts to join again after a drop",
            p.RECONNECT_BACKOFF),
    ]  # fmt: skip
    lines = [
        "// Generated by `python -m arena_core.protocol_schema` from arena_core/protocol.py.",
        "// Do not edit: change the protocol module and run the command again.",
    ]
    for name, doc, value in consts:
        lines.append("")
        if doc:
            lines.append(f"// {doc[0].upper()}{doc[1:]}.")
        if isinstance(value, dict):
            body = json.dumps(value, indent=2)
            lines.append(f"export const {name} = Object.freeze({body});")
        else:
            lines.append(f"export const {name} = {json.dumps(value)};")
    return "\n".join(lines) + "\n"


def differences(directory: Path = SCHEMA_DIR, browser: Path = BROWSER_MODULE) -> list[str]:
    """Names of the stale files: docs/schema/ ones by name, the browser module by path."""
    out = []
    want = generated()
    for name, text in want.items():
        f = directory / name
        if not f.is_file() or f.read_text(encoding="utf-8") != text:
            out.append(name)
    out += sorted(f.name for f in directory.glob("*.json") if f.name not in want)
    if not browser.is_file() or browser.read_text(encoding="utf-8") != browser_module():
        out.append(str(browser))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m arena_core.protocol_schema")
    ap.add_argument("--check", action="store_true", help="exit 1 if docs/schema/ is stale")
    ap.add_argument("--out", type=Path, default=SCHEMA_DIR)
    ap.add_argument("--browser-out", type=Path, default=BROWSER_MODULE)
    args = ap.parse_args(argv)
    if args.check:
        stale = differences(args.out, args.browser_out)
        for name in stale:
            print(f"stale: {args.out / name}", file=sys.stderr)
        return 1 if stale else 0
    args.out.mkdir(parents=True, exist_ok=True)
    for name, text in generated().items():
        (args.out / name).write_text(text, encoding="utf-8")
    for f in args.out.glob("*.json"):
        if f.name not in generated():
            f.unlink()
    args.browser_out.write_text(browser_module(), encoding="utf-8")
    print(f"wrote {len(generated())} files to {args.out}, and {args.browser_out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
