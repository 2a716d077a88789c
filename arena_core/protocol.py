"""Every message of the wire protocol: REST bodies and websocket messages.

This module is the single source of truth for the network boundary; the JSON
Schema and AsyncAPI files in ``docs/schema/`` are generated from it
(``python -m arena_core.protocol_schema``) and ``docs/protocol.md`` explains it.
Websocket messages are discriminated by their ``type`` field, one union per
direction. Changes after version 1 are additive only.

Poses and vectors are in the field frame of ``arena_core/geometry.py``
(metres, radians; x towards the goal the striker attacks, y left, theta CCW).
"""

from __future__ import annotations

import math
import os
from enum import StrEnum
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, model_validator

PROTOCOL_VERSION = 1
MAX_MESSAGE_BYTES = 64 * 1024

Finite = Annotated[float, Field(allow_inf_nan=False)]
Unit = Annotated[float, Field(ge=-1.0, le=1.0, allow_inf_nan=False)]
Seq = Annotated[int, Field(ge=0, le=2**53)]
JsonObject = dict[str, Any]


class ErrorCode(StrEnum):
    """The ``code`` of an ``error`` message; docs/protocol.md says when each is sent."""

    BAD_JSON = "bad_json"
    UNKNOWN_TYPE = "unknown_type"
    INVALID = "invalid"
    OUT_OF_RANGE = "out_of_range"
    TOO_LARGE = "too_large"
    RATE_LIMITED = "rate_limited"
    BAD_TOKEN = "bad_token"
    WRONG_ROLE = "wrong_role"
    JOIN_REQUIRED = "join_required"
    ALREADY_JOINED = "already_joined"
    BAD_SEQ = "bad_seq"
    BAD_TICK = "bad_tick"
    MATCH_NOT_FOUND = "match_not_found"
    BAD_ORIGIN = "bad_origin"
    TOO_MANY_CONNECTIONS = "too_many_connections"
    TOO_MANY_ERRORS = "too_many_errors"
    REPLACED = "replaced"
    NOT_NOW = "not_now"  # a concede with no trial in play, or after the kick


ADMIN_TOKEN_ENV = "ARENA_ADMIN_TOKEN"  # the admin token, for servers and their clients


def admin_headers() -> dict[str, str]:
    """``Authorization: Bearer T`` from ``ARENA_ADMIN_TOKEN`` if it is set, else nothing.

    Python clients send it on the admin routes (creating matches, claiming seats,
    reading demonstrations), so they work against a server started with
    ``--admin-token`` or ``--lan`` without the token on their command line.
    """
    token = os.environ.get(ADMIN_TOKEN_ENV, "").strip()
    return {"Authorization": f"Bearer {token}"} if token else {}


class CloseCode:
    """Websocket close codes; 4xxx are this protocol's own (RFC 6455 section 7.4.2)."""

    NORMAL = 1000  # the match is over, or the client left (a player's seat is freed at once)
    GOING_AWAY = 1001  # the server shuts down
    TOO_BIG = 1009  # a frame above the transport limit (1 MiB): the transport closes
    INTERNAL = 1011
    JOIN_REQUIRED = 4000  # the first message was not a valid ``join``
    BAD_TOKEN = 4001
    BAD_ORIGIN = 4003
    MATCH_NOT_FOUND = 4004
    TOO_MANY_ERRORS = 4008
    REPLACED = 4010  # the same seat joined again from another connection
    SLOW_CONSUMER = 4011  # the client did not read its messages; its queue overflowed
    TOO_MANY_CONNECTIONS = 4029


# Close codes after which joining again cannot help, with what to tell a person. 1000 is the
# match's end (or the client's own leave); the rest refuse the client for good. Any other
# close (1001, 1006, 1011, 4011, 4029, ...) is a drop: join again with the same token.
# agents.session_client and the browser (web/static/js/protocol.js, generated) read this table.
FINAL_CLOSES: dict[int, str] = {
    CloseCode.NORMAL: "the match is over",
    CloseCode.JOIN_REQUIRED: "the server refused the join message",
    CloseCode.BAD_TOKEN: "the seat token was refused (wrong, or the seat was freed after a drop)",
    CloseCode.BAD_ORIGIN: "the server refused this client's origin",
    CloseCode.MATCH_NOT_FOUND: "no such match, or it has ended",
    CloseCode.TOO_MANY_ERRORS: "the server closed the connection after too many errors",
    CloseCode.REPLACED: "this seat was opened in another connection (a tab, a window, a client)",
}

# The stick dead zone of every pad client (the browser's gamepad and ``arena teleop``):
# |v| <= it is noise, above it the value is rescaled to (0, 1]. Microsoft's XInput documents
# the Xbox 360 pad's left-stick noise floor as XINPUT_GAMEPAD_LEFT_THUMB_DEADZONE = 7849 of
# 32767 (0.24); the right stick's is 8689 (0.27). Not the BIS activity threshold psi (0.4).
STICK_DEAD_ZONE = 0.24

# How a client comes back after a drop (any close not in FINAL_CLOSES): the first attempt
# after ``first_s``, each next one ``factor`` times later up to ``max_s``, each delay drawn
# in ``[(1 - jitter) d, d]`` so that clients dropped together (a server restart) do not
# come back together (RFC 6455 section 7.2.3). Short: a seat is kept only for the match's
# grace period (10 s by default) after its connection drops. agents.session_client and the
# browser (web/static/js/protocol.js, generated) read these.
RECONNECT_BACKOFF: dict[str, float] = {"first_s": 0.2, "factor": 2.0, "max_s": 2.0, "jitter": 0.5}


class Clock(StrEnum):
    REALTIME = "realtime"
    LOCKSTEP = "lockstep"


class SeatKind(StrEnum):
    HUMAN = "human"  # open seat, a person over the websocket
    AGENT = "agent"  # the server plays it with an in-process agent
    REMOTE_AGENT = "remote_agent"  # open seat, a program over the websocket


class MatchStatus(StrEnum):
    WAITING = "waiting"  # open seats have not all joined yet
    RUNNING = "running"
    ENDED = "ended"


# The referee's outcomes (arena_core/types.py Outcome); "conceded": a player gave the trial up.
OutcomeName = Literal["goal", "saved", "missed", "timeout", "conceded"]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class Body(BaseModel):
    """REST request bodies, held to JSON's types as the OpenAPI document states them.

    Strict: a number is never a boolean or a string, an integer never ``2.0``, a
    boolean never ``1`` or ``"yes"`` (pydantic's lax mode took ``false`` as ``0.0``:
    Schemathesis found it); an integer is a number, as in JSON. FastAPI validates the
    decoded JSON, so an enum arrives as its string: an enum field is ``strict=False``
    (its value's string or the member, nothing else).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class Loose(BaseModel):
    """Server-to-client messages: the server builds them, so lax coercion is harmless."""

    model_config = ConfigDict(extra="forbid", frozen=True)


# --- shared pieces ---------------------------------------------------------------------


class PoseMsg(Loose):
    x: Finite
    y: Finite
    theta: Finite


class VecMsg(Loose):
    x: Finite
    y: Finite


class ActionMsg(Strict):
    """Fractions of maximum speed in the robot's own frame; see ``arena_core.types.Action``."""

    dx: Unit = 0.0
    dy: Unit = 0.0
    dtheta: Unit = 0.0
    kick: bool = False  # striker only
    dive: Annotated[int, Field(ge=-1, le=1)] = 0  # keeper only: +1 its own left, -1 its right


class ObservationMsg(Loose):
    own: PoseMsg
    opponent: PoseMsg
    ball: VecMsg
    ball_velocity: VecMsg
    kicked: bool
    opponent_dived: bool
    opponent_delay_s: Finite


class WorldStateMsg(Loose):
    striker: PoseMsg
    keeper: PoseMsg
    ball: VecMsg
    ball_velocity: VecMsg
    kicked: bool
    keeper_dive: Literal[-1, 0, 1]
    d_star: Finite | None


class TrialResultMsg(Loose):
    index: int
    seed: int
    outcome: OutcomeName
    duration_s: float
    kick_time_s: float | None
    final_d_star_m: float | None


# --- REST ------------------------------------------------------------------------------


class SeatSpec(Body):
    kind: Annotated[SeatKind, Field(strict=False)]
    agent: Annotated[str, Field(min_length=1, max_length=64)] | None = Field(
        default=None, description="agent name for 'agent' (required) and 'remote_agent' (a label)"
    )
    templates: Annotated[str, Field(min_length=1, max_length=200)] | None = Field(
        default=None,
        description="for an 'agent' seat of the BIS striker: which of the server's template "
        "files it plays from, by name (GET /api/templates); default: the server's default",
    )


class TemplatesRef(Loose):
    """The shaping templates a BIS striker played from: file name, sha256 of its bytes (12 hex)."""

    file: str
    sha256: str


class TemplateSet(Loose):
    """One of the template files a server was given (``GET /api/templates``)."""

    name: str  # what a SeatSpec's ``templates`` names: the file name, or "shipped"
    file: str
    sha256: str
    default: bool
    demonstrations: int
    tactics: int
    regions: int
    target_regions: int


class SensingSpec(Body):
    opponent_delay_s: Annotated[float, Field(ge=0.0, le=5.0, allow_inf_nan=False)] = 0.2
    full_visibility: bool = False


class StudySpec(Body):
    """A user-study session this match belongs to; stored with the match, never sent to seats."""

    participant: Annotated[str, Field(min_length=1, max_length=64)]
    schedule: list[Any] = Field(default_factory=list, max_length=1000)
    condition: Annotated[str, Field(max_length=64)] | None = None
    notes: Annotated[str, Field(max_length=4000)] | None = None


class MatchCreate(Body):
    """Body of ``POST /api/matches``."""

    trials: Annotated[int, Field(ge=1, le=1000)] = 5
    clock: Annotated[Clock, Field(strict=False)] = Clock.REALTIME
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0
    time_limit_s: Annotated[float, Field(gt=0.0, le=3600.0, allow_inf_nan=False)] = 60.0
    sensing: SensingSpec = SensingSpec()
    striker: SeatSpec = SeatSpec(kind=SeatKind.HUMAN)
    keeper: SeatSpec = SeatSpec(kind=SeatKind.AGENT, agent="hag")
    label: Annotated[str, Field(max_length=200)] = ""
    study: StudySpec | None = None
    lockstep_deadline_s: Annotated[float, Field(gt=0.0, le=30.0, allow_inf_nan=False)] = 1.0
    intermission_s: Annotated[float, Field(ge=0.0, le=30.0, allow_inf_nan=False)] | None = Field(
        default=None, description="pause between trials; default 2 s realtime, 0 s lockstep"
    )


class SeatInfo(Loose):
    kind: SeatKind
    agent: str | None
    claimed: bool  # a token was handed out (always true for 'agent' seats)
    connected: bool
    token: str | None = None  # only in the answer to the creator or the claimer
    templates: TemplatesRef | None = None  # an in-process BIS seat's shaping templates


class MatchInfo(Loose):
    id: str
    label: str
    status: MatchStatus
    clock: Clock
    trials: int
    seed: int
    time_limit_s: float
    control_dt: float
    sensing: SensingSpec
    seats: dict[Literal["striker", "keeper"], SeatInfo]
    trial: int  # index of the current (or next) trial
    results: list[TrialResultMsg]
    lockstep_deadline_s: float
    intermission_s: float
    hold_s: float
    grace_s: float
    created_at: float  # unix time
    ended_at: float | None = None
    end_reason: str | None = None
    misses: dict[Literal["striker", "keeper"], int] = Field(default_factory=dict)
    has_study: bool = False
    ws_path: str = ""
    spectators: int = 0  # connections watching the match now (the viewer is one)
    paused: bool = False  # an operator paused it (no tick, no trial starts until resumed)


class SeatToken(Loose):
    """Answer of ``POST /api/matches/{id}/seats/{role}``."""

    match_id: str
    role: Literal["striker", "keeper"]
    token: str
    ws_url: str


class TrialRecord(Loose):
    match_id: str
    index: int
    seed: int
    outcome: OutcomeName
    duration_s: float
    kick_time_s: float | None
    final_d_star_m: float | None
    misses: dict[Literal["striker", "keeper"], int]
    human_roles: list[Literal["striker", "keeper"]]
    successful: dict[Literal["striker", "keeper"], bool]  # human roles only
    recorded_at: float
    # The shaping templates of the match's in-process BIS seats, by role.
    templates: dict[Literal["striker", "keeper"], TemplatesRef] = Field(default_factory=dict)
    # 1: every human seat was held by its player for the whole trial; 0: not (a drop, a
    # freed seat); None: recorded before the server kept it. Only held trials are data.
    seat_held: bool | None = None


class AnnotationPatch(Body):
    """Body of ``PATCH /api/matches/{id}/trials/{index}/annotation``."""

    successful: bool
    role: Literal["striker", "keeper"] | None = Field(
        default=None, description="which human seat; may be left out when only one was human"
    )


class Demonstration(Loose):
    match_id: str
    trial: int
    role: Literal["striker", "keeper"]
    outcome: OutcomeName
    successful: bool
    source: Literal["outcome", "manual"]
    participant: str | None
    trace_url: str


class Health(Loose):
    status: Literal["ok"]
    protocol_version: int
    matches: int
    running: int
    connections: int
    uptime_s: float
    db: str
    viewer_url: str | None = None  # `arena serve --viewer-url`: the lobby links to it


class ApiError(Loose):
    detail: str


# --- websocket: client to server -------------------------------------------------------


class Join(Strict):
    # the document says what ``_frames_to_answer`` refuses (a client generated from the
    # schema would send it; make fuzz found the gap): a player's observations=false needs
    # with_state=true
    model_config = ConfigDict(
        json_schema_extra={
            "if": {
                "properties": {
                    "observations": {"const": False},
                    "role": {"enum": ["striker", "keeper"]},
                },
                "required": ["observations"],
            },
            "then": {"properties": {"with_state": {"const": True}}, "required": ["with_state"]},
        }
    )
    type: Literal["join"]
    role: Literal["striker", "keeper", "spectator"]
    token: Annotated[str, Field(max_length=200)] | None = None
    client: Annotated[str, Field(max_length=100)] = ""
    with_state: bool = False  # a player that also wants the true state (for a display)
    # False: a player that draws and answers from the state frames (a browser page) and
    # gets no observation frames; needs ``with_state``. Agents and teleop keep the default.
    observations: bool = True

    @model_validator(mode="after")
    def _frames_to_answer(self) -> Join:
        if not self.observations and not self.with_state and self.role != "spectator":
            raise ValueError(
                "observations=false needs with_state=true: a player must get one kind of frame"
            )
        return self


class Input(Strict):
    type: Literal["input"]
    seq: Seq  # strictly increasing per seat (across reconnections); newest wins
    tick: Annotated[int, Field(ge=0)]  # the tick of the observation this answers
    action: ActionMsg
    role: Literal["striker", "keeper"] | None = None  # optional check against the seat


class ClientAnnotation(Strict):
    type: Literal["annotation"]
    tick: Annotated[int, Field(ge=0)]
    data: JsonObject


class Ping(Strict):
    type: Literal["ping"]
    id: Annotated[int, Field(ge=0, le=2**53)]
    client_time: Finite | None = None


class Leave(Strict):
    """A player gives its seat up now (freed at once, unlike a drop); then the server closes."""

    type: Literal["leave"]


class Concede(Strict):
    """A player gives the current trial up (before the kick): outcome ``conceded``."""

    type: Literal["concede"]


ClientMessage = Annotated[
    Join | Input | ClientAnnotation | Ping | Leave | Concede, Field(discriminator="type")
]


# --- websocket: server to client -------------------------------------------------------


class Seeds(Loose):
    set_seed: int
    agent_seed: int | None  # this seat's ``agent_seed(set_seed, role)``; None for spectators
    agent_seeds: dict[Literal["striker", "keeper"], int]


class Snapshot(Loose):
    """Where the match stands: sent in every ``welcome``, so a reconnection resumes from it."""

    status: MatchStatus
    trial: int
    in_trial: bool
    tick: int
    t: float
    time_left_s: float
    results: list[TrialResultMsg]
    last_seq: int | None  # the newest input seq the server took from this seat
    observation: ObservationMsg | None = None  # players, during a trial
    state: WorldStateMsg | None = None  # spectators and with_state players, during a trial


class Welcome(Loose):
    type: Literal["welcome"] = "welcome"
    protocol_version: int = PROTOCOL_VERSION
    role: Literal["striker", "keeper", "spectator"]
    resumed: bool
    match: MatchInfo
    geometry: dict[str, float]
    trial_config: JsonObject
    clock: Clock
    control_dt: float
    seeds: Seeds
    snapshot: Snapshot


class ObservationFrame(Loose):
    type: Literal["observation"] = "observation"
    trial: int
    tick: int
    t: float
    time_left_s: float
    obs: ObservationMsg
    ack_seq: int | None  # newest input seq of this seat applied before this tick


class StateFrame(Loose):
    type: Literal["state"] = "state"
    trial: int
    tick: int
    t: float
    time_left_s: float
    state: WorldStateMsg
    actions: dict[Literal["striker", "keeper"], ActionMsg]  # applied in the step to this tick
    ack_seq: dict[Literal["striker", "keeper"], int | None]


EventKind = Literal[
    "trial_start",
    "kick",
    "kick_rejected",
    "ball_struck",
    "dive",
    "keeper_touch",
    "post",
    "outcome",
    "trial_recorded",
    "set_end",
    "match_end",
    "seat_joined",
    "seat_dropped",
    "seat_resumed",
    "seat_freed",
    "input_missed",
    "concede",
    "match_paused",
    "match_resumed",
]


class EventMsg(Loose):
    type: Literal["event"] = "event"
    kind: EventKind
    trial: int
    tick: int
    t: float
    detail: JsonObject = Field(default_factory=dict)


class AnnotationFrame(Loose):
    type: Literal["annotation"] = "annotation"
    trial: int
    tick: int
    role: Literal["striker", "keeper"]
    data: JsonObject


class Pong(Loose):
    type: Literal["pong"] = "pong"
    id: int
    client_time: float | None
    server_time: float  # unix time
    tick: int


class ErrorMsg(Loose):
    type: Literal["error"] = "error"
    code: ErrorCode
    message: str
    ref: str | None = None  # the ``type`` of the offending message, when known


ServerMessage = Annotated[
    Welcome | ObservationFrame | StateFrame | EventMsg | AnnotationFrame | Pong | ErrorMsg,
    Field(discriminator="type"),
]

ClientMsg = Join | Input | ClientAnnotation | Ping | Leave | Concede  # a parsed client message
CLIENT_ADAPTER: TypeAdapter[ClientMsg] = TypeAdapter(ClientMessage)
SERVER_ADAPTER: TypeAdapter[
    Welcome | ObservationFrame | StateFrame | EventMsg | AnnotationFrame | Pong | ErrorMsg
] = TypeAdapter(ServerMessage)


# --- parsing ---------------------------------------------------------------------------

_RANGE_ERRORS = frozenset(
    {"finite_number", "less_than_equal", "greater_than_equal", "less_than", "greater_than"}
)


def parse_client_message(
    data: str | bytes,
) -> ClientMsg | ErrorMsg:
    """A valid client message, or the ``error`` to answer it with; never raises."""
    size = len(data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data)
    if size > MAX_MESSAGE_BYTES:
        return ErrorMsg(
            code=ErrorCode.TOO_LARGE, message=f"message of {size} bytes > {MAX_MESSAGE_BYTES}"
        )
    try:
        return CLIENT_ADAPTER.validate_json(data)
    except ValidationError as e:
        return _classify(e, data)
    except (ValueError, TypeError, RecursionError) as e:  # pragma: no cover - defensive
        return ErrorMsg(code=ErrorCode.BAD_JSON, message=f"cannot parse: {type(e).__name__}")


def _classify(e: ValidationError, data: str | bytes) -> ErrorMsg:
    errors = e.errors(include_url=False, include_input=False, include_context=False)
    first = errors[0]
    kind = first["type"]
    if kind == "json_invalid":
        return ErrorMsg(code=ErrorCode.BAD_JSON, message="not valid JSON")
    if kind in ("union_tag_not_found", "union_tag_invalid"):
        return ErrorMsg(code=ErrorCode.UNKNOWN_TYPE, message="missing or unknown 'type'")
    if kind in ("dict_type", "model_type") and not first["loc"]:
        return ErrorMsg(code=ErrorCode.INVALID, message="a message is a JSON object")
    ref = str(first["loc"][0]) if first["loc"] else None
    where = ".".join(str(p) for p in first["loc"][1:]) or "(message)"
    if any(err["type"] in _RANGE_ERRORS for err in errors):
        return ErrorMsg(
            code=ErrorCode.OUT_OF_RANGE, message=f"{where}: {first['msg']}"[:300], ref=ref
        )
    return ErrorMsg(code=ErrorCode.INVALID, message=f"{where}: {first['msg']}"[:300], ref=ref)


def encode(message: BaseModel) -> str:
    """Compact JSON of a server message (floats round-trip exactly)."""
    return message.model_dump_json(exclude_none=False)


def finite_or_none(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else v
