"""The client side of a match with no I/O: server text in, events and texts to send out.

The mirror of the server's ``server.match_rules.MatchRules`` (and of websockets'
sans-I/O ``Connection``): ``ClientCore`` reads what the server sends and says what
it means for one seat (or a spectator) as events, plain data, and writes the texts
the client sends. It never awaits, sleeps, reads a clock or opens a socket, so a
test drives it with hand-written server texts; the clients are shells that move
texts between it and a websocket (``agents.session_client.SessionClient``)::

    core = ClientCore(Role.STRIKER)
    ... send core.join_text(token, client="me/1"), then for each text received:
    for event in core.receive(text):
        if isinstance(event, Act) and event.in_play:
            ... send core.input_text(event.tick, agent.act(event.obs))
        elif isinstance(event, MatchOver):
            ...

It keeps what a seat must carry across reconnections: the input numbering
(continued above a welcome's ``snapshot.last_seq``), the trial in play, the last
trial with an outcome and the last one the server recorded, the match's results,
and whether the match is over.

Events, by ``name`` (``CLIENT_EVENTS``; the browser's ``web/static/js/client_events.js``
is generated from this module, ``python -m agents.client_core``):

- ``joined``: a welcome (``first``: the core's first);
- ``act``: an observation frame, to answer with an input for its ``tick``;
  ``in_play``: of the trial the core has in play (an agent acts on those only);
- ``state``: a state frame (spectators, and players that asked ``with_state``);
- ``trial_started``: a ``trial_start`` event, or a welcome whose snapshot shows a
  trial in play that the core had not started (``joined_mid_trial``);
- ``outcome``: a trial's outcome (``played``: it was the core's trial in play);
- ``recorded``: the server committed a trial (``trial_recorded``);
- ``set_over``: the set's results (``set_end``);
- ``seat_changed``: a seat joined, dropped, resumed or was freed;
- ``match_over``: ``match_end``, with its reason and the next match, if any;
- ``annotation``, ``pong``, ``error``: those messages;
- ``happened``: any other event (kick, kick_rejected, dive, post, input_missed, ...);
- ``unreadable``: text that is not JSON, has an unknown ``type`` or ``kind`` (a newer
  server: changes after version 1 are additive), or does not fit its model. It is
  reported, never raised: one bad message does not end a client.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, NamedTuple, get_args

import msgspec
from pydantic import ValidationError

from arena_core.protocol import (
    SERVER_ADAPTER,
    AnnotationFrame,
    Clock,
    ErrorMsg,
    EventKind,
    EventMsg,
    ObservationFrame,
    ObservationMsg,
    Pong,
    StateFrame,
    Welcome,
)
from arena_core.types import Action, Observation, Pose, Role, Vec2, sanitize_action

BROWSER_MODULE = Path(__file__).resolve().parents[1] / "web" / "static" / "js" / "client_events.js"

# --- decoding ------------------------------------------------------------------------


class ObsFrame(NamedTuple):
    """An observation frame, decoded without pydantic (it arrives every tick)."""

    trial: int
    tick: int
    obs: Observation
    time_left_s: float = 0.0


def observation_from(tick: int, t: float, o: ObservationMsg) -> Observation:
    return Observation(
        tick,
        t,
        Pose(o.own.x, o.own.y, o.own.theta),
        Pose(o.opponent.x, o.opponent.y, o.opponent.theta),
        Vec2(o.ball.x, o.ball.y),
        Vec2(o.ball_velocity.x, o.ball_velocity.y),
        o.kicked,
        o.opponent_dived,
        o.opponent_delay_s,
    )


def _pose(d: dict[str, Any]) -> Pose:
    return Pose(float(d["x"]), float(d["y"]), float(d["theta"]))


def _vec(d: dict[str, Any]) -> Vec2:
    return Vec2(float(d["x"]), float(d["y"]))


_DECODER = msgspec.json.Decoder()  # JSON to plain Python values, several times json's speed
_ENCODER = msgspec.json.Encoder()

ServerModel = Welcome | ObservationFrame | StateFrame | EventMsg | AnnotationFrame | Pong | ErrorMsg


def decode_server_message(text: str | bytes) -> ObsFrame | ServerModel:
    """A server message: observation frames by hand (hot path), the rest through pydantic.

    An observation frame that lacks a field or has one of the wrong type goes
    through the protocol's model too, which raises its usual validation error,
    and so does text that is not JSON.
    """
    try:
        d = _DECODER.decode(text)
    except msgspec.DecodeError:
        return SERVER_ADAPTER.validate_json(text)  # raises the model's json_invalid error
    return decode_server_value(d)


def decode_server_value(d: object) -> ObsFrame | ServerModel:
    """``decode_server_message`` of JSON already decoded (a dict); raises ValidationError."""
    if isinstance(d, dict) and d.get("type") == "observation":
        try:
            o = d["obs"]
            tick = int(d["tick"])
            obs = Observation(
                tick,
                float(d["t"]),
                _pose(o["own"]),
                _pose(o["opponent"]),
                _vec(o["ball"]),
                _vec(o["ball_velocity"]),
                bool(o["kicked"]),
                bool(o["opponent_dived"]),
                float(o["opponent_delay_s"]),
            )
            return ObsFrame(int(d["trial"]), tick, obs, float(d.get("time_left_s", 0.0)))
        except (KeyError, TypeError, ValueError):
            pass
    return SERVER_ADAPTER.validate_python(d)


def wire_action(a: Action, role: Role) -> dict[str, Any]:
    """An action as the ``input`` message's ``action``: clamped as the core clamps it
    in-process, without the other role's command (a keeper's kick is ignored there)."""
    a = sanitize_action(a)
    out: dict[str, Any] = {"dx": a.dx, "dy": a.dy, "dtheta": a.dtheta}
    if role is Role.STRIKER:
        out["kick"] = a.kick
    else:
        out["dive"] = a.dive
    return out


# --- events --------------------------------------------------------------------------
# Plain data, not to be changed by their reader (not frozen: an ``act`` is made every tick,
# and a frozen dataclass is about four times as slow to make).


@dataclass(slots=True)
class Joined:
    name: ClassVar[str] = "joined"
    welcome: Welcome
    first: bool  # the core's first welcome (an agent is reset on it)


@dataclass(slots=True)
class Act:
    name: ClassVar[str] = "act"
    trial: int
    tick: int
    obs: Observation
    time_left_s: float
    in_play: bool  # of the trial the core has in play


@dataclass(slots=True)
class StateSeen:
    name: ClassVar[str] = "state"
    frame: StateFrame


@dataclass(slots=True)
class TrialStarted:
    name: ClassVar[str] = "trial_started"
    trial: int
    time_limit_s: float | None
    joined_mid_trial: bool  # read from a welcome's snapshot, not a trial_start event


@dataclass(slots=True)
class TrialOutcome:
    name: ClassVar[str] = "outcome"
    trial: int
    outcome: str  # arena_core.types.Outcome's value
    reason: str
    played: bool  # the core had this trial in play (an agent's end_trial is due)
    detail: Mapping[str, Any]


@dataclass(slots=True)
class Recorded:
    name: ClassVar[str] = "recorded"
    trial: int
    result: Mapping[str, Any]  # a TrialResultMsg as JSON


@dataclass(slots=True)
class SetOver:
    name: ClassVar[str] = "set_over"
    results: list[Any]


SeatChange = Literal["joined", "dropped", "resumed", "freed"]


@dataclass(slots=True)
class SeatChanged:
    name: ClassVar[str] = "seat_changed"
    role: str
    change: SeatChange
    trial: int
    detail: Mapping[str, Any]


@dataclass(slots=True)
class MatchOver:
    name: ClassVar[str] = "match_over"
    reason: str | None
    next_match: str | None


@dataclass(slots=True)
class AnnotationSeen:
    name: ClassVar[str] = "annotation"
    frame: AnnotationFrame


@dataclass(slots=True)
class PongSeen:
    name: ClassVar[str] = "pong"
    pong: Pong


@dataclass(slots=True)
class ServerError:
    name: ClassVar[str] = "error"
    error: ErrorMsg


@dataclass(slots=True)
class Happened:
    name: ClassVar[str] = "happened"
    event: EventMsg


@dataclass(slots=True)
class Unreadable:
    name: ClassVar[str] = "unreadable"
    reason: str
    text: str  # the message's first 200 characters


ClientEvent = (
    Joined
    | Act
    | StateSeen
    | TrialStarted
    | TrialOutcome
    | Recorded
    | SetOver
    | SeatChanged
    | MatchOver
    | AnnotationSeen
    | PongSeen
    | ServerError
    | Happened
    | Unreadable
)
EVENT_CLASSES: tuple[type[ClientEvent], ...] = get_args(ClientEvent)
CLIENT_EVENTS: tuple[str, ...] = tuple(c.name for c in EVENT_CLASSES)

# Which client event each server message becomes: by the message's ``type``, and for an
# ``event`` by its ``kind`` (any kind not listed: ``happened``). The browser reads both.
EVENT_OF_TYPE: dict[str, str] = {
    "welcome": Joined.name,
    "observation": Act.name,
    "state": StateSeen.name,
    "annotation": AnnotationSeen.name,
    "pong": PongSeen.name,
    "error": ServerError.name,
}
EVENT_OF_KIND: dict[str, str] = {
    "trial_start": TrialStarted.name,
    "outcome": TrialOutcome.name,
    "trial_recorded": Recorded.name,
    "set_end": SetOver.name,
    "seat_joined": SeatChanged.name,
    "seat_dropped": SeatChanged.name,
    "seat_resumed": SeatChanged.name,
    "seat_freed": SeatChanged.name,
    "match_end": MatchOver.name,
}
_KINDS = frozenset(get_args(EventKind))


# --- the core ------------------------------------------------------------------------


@dataclass
class ClientCore:
    """One client's view of one match: a seat (``Role``) or ``"spectator"``."""

    role: Role | str = "spectator"
    seq: int = 0  # the newest input seq sent (or taken by the server, after a welcome)
    joins: int = 0  # welcomes read
    welcome: Welcome | None = None  # the newest
    clock: Clock | None = None
    trial: int = -1  # the trial in play, or the last one
    in_trial: bool = False
    finished: int | None = None  # the last trial with an outcome
    recorded: int | None = None  # the last trial the server committed
    results: list[Any] = field(default_factory=list)  # the match's, as TrialResultMsg JSON
    over: bool = False
    end_reason: str | None = None
    next_match: str | None = None
    errors: list[ErrorMsg] = field(default_factory=list)
    unreadable: int = 0  # messages that could not be read
    _seat: Role | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        name = self.role_name
        self._seat = Role(name) if name in ("striker", "keeper") else None

    @property
    def role_name(self) -> str:
        return self.role.value if isinstance(self.role, Role) else self.role

    @property
    def player(self) -> bool:
        return self._seat is not None

    # --- what the client sends ---------------------------------------------------------

    def join_text(
        self, token: str | None = None, client: str = "", with_state: bool = False
    ) -> str:
        join: dict[str, Any] = {"type": "join", "role": self.role_name, "client": client}
        if token is not None:
            join["token"] = token
        if with_state:
            join["with_state"] = True
        return json.dumps(join)

    def next_seq(self) -> int:
        self.seq += 1
        return self.seq

    def input_bytes(self, tick: int, action: Action) -> bytes:
        """The next numbered ``input`` for ``tick``, as UTF-8 JSON (send it as text)."""
        role = self._seat
        if role is None:
            raise ValueError(f"a {self.role_name} sends no inputs")
        self.seq += 1
        msg = {"type": "input", "seq": self.seq, "tick": tick, "action": wire_action(action, role)}
        return _ENCODER.encode(msg)

    def input_text(self, tick: int, action: Action) -> str:
        return self.input_bytes(tick, action).decode()

    @staticmethod
    def annotation_text(tick: int, data: Mapping[str, Any]) -> str:
        return json.dumps({"type": "annotation", "tick": tick, "data": dict(data)})

    @staticmethod
    def ping_text(ping_id: int, client_time: float | None) -> str:
        return json.dumps({"type": "ping", "id": ping_id, "client_time": client_time})

    @staticmethod
    def concede_text() -> str:
        return '{"type":"concede"}'

    @staticmethod
    def leave_text() -> str:
        return '{"type":"leave"}'

    # --- what the server sends ---------------------------------------------------------

    def receive(self, text: str | bytes) -> list[ClientEvent]:
        """The events of one server message (never raises on bad text: ``Unreadable``)."""
        try:
            m = decode_server_message(text)
        except ValidationError as e:
            return [self._unreadable(e, text)]
        return self._take(m)

    def receive_value(self, value: object) -> list[ClientEvent]:
        """``receive`` of a message already decoded from JSON (a dict)."""
        try:
            m = decode_server_value(value)
        except ValidationError as e:
            return [self._unreadable(e, json.dumps(value, default=str))]
        return self._take(m)

    def receive_batch(self, texts: Iterable[str | bytes]) -> list[ClientEvent]:
        """The events of messages that arrived together, with one ``act`` only: the
        newest observation's (realtime: an agent answers the newest, skipping the rest)."""
        events = [e for t in texts for e in self.receive(t)]
        last = max((i for i, e in enumerate(events) if type(e) is Act), default=-1)
        return [e for i, e in enumerate(events) if type(e) is not Act or i == last]

    def _unreadable(self, e: ValidationError, text: str | bytes) -> Unreadable:
        self.unreadable += 1
        first = e.errors(include_url=False, include_input=False, include_context=False)[0]
        kind = first["type"]
        if kind == "json_invalid":
            reason = "not valid JSON"
        elif kind in ("union_tag_not_found", "union_tag_invalid"):
            reason = "missing or unknown 'type'"
        else:
            where = ".".join(str(p) for p in first["loc"]) or "(message)"
            reason = f"{where}: {first['msg']}"
        shown = text.decode("utf-8", "replace") if isinstance(text, bytes) else text
        return Unreadable(reason, shown[:200])

    def _take(self, m: ObsFrame | ServerModel) -> list[ClientEvent]:
        if type(m) is ObsFrame:
            in_play = self.in_trial and m.trial == self.trial
            return [Act(m.trial, m.tick, m.obs, m.time_left_s, in_play)]
        if isinstance(m, ObservationFrame):  # the model read it (the hand decoder did not)
            obs = observation_from(m.tick, m.t, m.obs)
            in_play = self.in_trial and m.trial == self.trial
            return [Act(m.trial, m.tick, obs, m.time_left_s, in_play)]
        if isinstance(m, StateFrame):
            return [StateSeen(m)]
        if isinstance(m, EventMsg):
            return self._event(m)
        if isinstance(m, Welcome):
            return self._welcome(m)
        if isinstance(m, AnnotationFrame):
            return [AnnotationSeen(m)]
        if isinstance(m, Pong):
            return [PongSeen(m)]
        assert isinstance(m, ErrorMsg)
        self.errors.append(m)
        return [ServerError(m)]

    def _welcome(self, w: Welcome) -> list[ClientEvent]:
        self.joins += 1
        self.welcome, self.clock = w, w.clock
        snap = w.snapshot
        self.seq = max(self.seq, snap.last_seq or 0)
        for r in snap.results:
            self._add_result(r.model_dump(mode="json"))
        if snap.results:
            last = snap.results[-1].index
            self.finished = self.recorded = max(self.recorded or -1, last)
        out: list[ClientEvent] = [Joined(w, first=self.joins == 1)]
        if snap.in_trial and not (self.in_trial and self.trial == snap.trial):
            self.trial, self.in_trial = snap.trial, True  # joined in the middle of a trial
            out.append(TrialStarted(snap.trial, w.match.time_limit_s, joined_mid_trial=True))
        elif not snap.in_trial:
            self.in_trial = False  # between trials (one may have ended while away)
        return out

    def _event(self, e: EventMsg) -> list[ClientEvent]:
        d, kind = e.detail, e.kind
        if kind == "trial_start":
            index = d.get("index", e.trial)
            self.trial, self.in_trial = int(index), True
            limit = d.get("time_limit_s")
            return [TrialStarted(self.trial, None if limit is None else float(limit), False)]
        if kind == "outcome":
            played = self.in_trial and e.trial == self.trial
            if played:
                self.in_trial = False
            self.finished = e.trial
            return [
                TrialOutcome(e.trial, str(d.get("outcome")), str(d.get("reason") or ""), played, d)
            ]
        if kind == "trial_recorded":
            self.recorded = e.trial
            result = d.get("result")
            if isinstance(result, Mapping):
                self._add_result(result)
            return [Recorded(e.trial, result if isinstance(result, Mapping) else {})]
        if kind == "set_end":
            results = d.get("results")
            if isinstance(results, list):
                self.results = list(results)
            return [SetOver(list(self.results))]
        if kind in ("seat_joined", "seat_dropped", "seat_resumed", "seat_freed"):
            change: SeatChange = kind.removeprefix("seat_")  # type: ignore[assignment]
            return [SeatChanged(str(d.get("role")), change, e.trial, d)]
        if kind == "match_end":
            self.over, self.in_trial = True, False
            reason, nxt = d.get("reason"), d.get("next_match")
            self.end_reason = None if reason is None else str(reason)
            self.next_match = nxt if isinstance(nxt, str) and nxt else None
            return [MatchOver(self.end_reason, self.next_match)]
        return [Happened(e)]

    def _add_result(self, result: Mapping[str, Any]) -> None:
        if all(
            not isinstance(r, Mapping) or r.get("index") != result.get("index")
            for r in self.results
        ):
            self.results.append(dict(result))


# --- the browser's copy of the names -------------------------------------------------


def browser_module() -> str:
    """web/static/js/client_events.js: the event names and which message gives which."""
    assert set(EVENT_OF_KIND) <= _KINDS
    consts = [
        ("CLIENT_EVENT", "the client core's events, by name",
            {n.upper(): n for n in CLIENT_EVENTS}),
        ("EVENT_OF_TYPE", "the event a server message gives, by its `type`", EVENT_OF_TYPE),
        ("EVENT_OF_KIND", "the event an `event` message gives, by its `kind` (else happened)",
            EVENT_OF_KIND),
    ]  # fmt: skip
    lines = [
        "// Generated by `python -m agents.client_core` from agents/client_core.py.",
        "// Do not edit: change the client core and run the command again.",
    ]
    for name, doc, value in consts:
        lines += [
            "",
            f"// {doc[0].upper()}{doc[1:]}.",
            f"export const {name} = Object.freeze({json.dumps(value, indent=2)});",
        ]
    lines += [
        "",
        "// The client event a server message gives (a message already decoded from JSON).",
        "export function clientEventOf(m) {",
        '  if (m && m.type === "event") return EVENT_OF_KIND[m.kind] || CLIENT_EVENT.HAPPENED;',
        "  return (m && EVENT_OF_TYPE[m.type]) || CLIENT_EVENT.UNREADABLE;",
        "}",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    text = browser_module()
    if args == ["--check"]:
        same = BROWSER_MODULE.is_file() and BROWSER_MODULE.read_text(encoding="utf-8") == text
        if not same:
            print(f"stale: {BROWSER_MODULE}", file=sys.stderr)
        return 0 if same else 1
    if args:
        print("usage: python -m agents.client_core [--check]", file=sys.stderr)
        return 2
    BROWSER_MODULE.write_text(text, encoding="utf-8")
    print(f"wrote {BROWSER_MODULE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
