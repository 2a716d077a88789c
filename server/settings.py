"""Start-up settings of the match server (``arena serve`` fills them from its flags).

docs/server.md, "Security and limits", lists every limit, its default, the flag
that changes it and what a client sees when it hits it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from agents.bis.templates import TemplateFile

CHECKOUT = Path(__file__).resolve().parents[1]
DEFAULT_DB = CHECKOUT / "data" / "arena.sqlite3"
DEFAULT_STATIC = CHECKOUT / "web" / "static"
DEFAULT_STUDY = CHECKOUT / "studies" / "paper2013.toml"  # the paper's protocol (docs/study.md)
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")  # as a Host header writes them


@dataclass(frozen=True, slots=True)
class ServerSettings:
    db_path: Path = DEFAULT_DB
    admin_token: str | None = None  # None: admin routes are open (the server binds 127.0.0.1)
    static_dir: Path | None = DEFAULT_STATIC
    grace_s: float = 10.0  # a dropped player keeps its seat this long
    hold_s: float = 0.25  # realtime: an input is held this long, then neutral
    # websocket connections that are not a seat's player (spectators, not yet joined);
    # a seat's player with its token is always admitted
    max_connections: int = 1024
    max_connections_per_match: int = 256  # spectators of one match
    max_spectators_per_address: int = 64  # spectators and unjoined sockets of one address
    max_inputs_per_tick: int = 8  # per seat, inputs (and annotations) between two ticks
    max_pings_per_s: float = 20.0
    max_errors: int = 50  # errors on one connection (decaying) before it is closed
    errors_decay_per_s: float = 5.0  # the error count falls this much a second
    outbox_limit: int = 1024  # queued messages per client before it counts as not reading
    # token buckets per connection (rate a second, burst): a spectator's (or a not yet
    # joined socket's) messages and bytes; a seat's bytes (its inputs are bounded per tick)
    watcher_messages_per_s: float = 50.0
    watcher_message_burst: float = 100.0
    watcher_bytes_per_s: float = 32 * 1024.0
    watcher_byte_burst: float = 64 * 1024.0
    seat_bytes_per_s: float = 1024 * 1024.0
    seat_byte_burst: float = 2 * 1024 * 1024.0
    annotation_bytes_per_trial: int = 1024 * 1024  # per seat, a trial's annotations
    annotations_per_trial: int = 20_000  # per seat
    join_timeout_s: float = 10.0  # a websocket must send its join within this
    allowed_origins: tuple[str, ...] = ()  # besides the server's own origin
    allowed_hosts: tuple[str, ...] = ("*",)  # Host header allow-list; arena serve narrows it
    # transport (server/transport.py): per address TCP connections (0: no limit),
    # time to send a request's headers, time a write may wait for the peer to read
    max_tcp_per_address: int = 0
    header_timeout_s: float = 10.0
    body_timeout_s: float = 10.0  # a request's body must arrive within this of its headers
    write_timeout_s: float = 10.0
    max_write_buffer_bytes: int = 4 * 1024 * 1024  # pongs and frames not yet read by the peer
    control_frames_per_s: float = 10.0  # websocket pings and pongs a client sends (burst 2x)
    # new websockets per address (a second, burst); an address whose connection was cut
    # for abuse (pings, pongs left unread, 1007, 1009, 4008) is refused (429) for the
    # back-off, doubled at each offence; the exempt addresses (the server's own machine's
    # programs: tools, tests) are never limited
    websockets_per_s: float = 10.0
    websocket_burst: float = 30.0
    abuse_backoff_s: float = 1.0
    abuse_backoff_max_s: float = 30.0
    reconnect_exempt: tuple[str, ...] = ("127.0.0.1", "::1")
    # HTTP requests per address (a second, burst; 0: no limit), the exempt addresses above
    # excepted; past it 429 with Retry-After, answered after the wait (at most 1 s)
    rest_requests_per_s: float = 20.0
    rest_burst: float = 60.0
    # the kernel's send buffer of each connection (0: its autotuning, up to megabytes):
    # bounded, so that a peer that stops reading backs writes up within seconds
    socket_send_buffer_bytes: int = 64 * 1024
    max_waiting_matches: int = 64  # matches whose open seats have not all joined
    waiting_expiry_s: float = 3600.0  # a waiting match ends after this ("expired")
    exhibition: bool = False  # keep an agent-vs-agent match running for visitors
    exhibition_striker: str | None = None  # None: bis if registered, else feint
    exhibition_keeper: str = "hag"
    exhibition_trials: int = 5
    ended_match_linger_s: float = 60.0  # an ended match stays in memory this long
    # glibc's free memory given back (malloc_trim, in a worker thread) this often; 0: never
    malloc_trim_every_s: float = 60.0
    # a lockstep match of in-process agents only is played in a worker process
    # (server/lockstep_worker.py); False: on the event loop, paced (server/lockstep_pacing.py)
    lockstep_worker: bool = True
    # arena serve --templates: BIS seats play from the first; a seat spec may name another
    template_files: tuple[TemplateFile, ...] = ()
    viewer_url: str | None = None  # the 3D viewer's address, for the lobby's link to it
    # arena serve --study FILE: the protocol the study page and arena teleop --study follow
    # (None: no study is served; a checkout without the default file serves none)
    study_file: Path | None = DEFAULT_STUDY if DEFAULT_STUDY.is_file() else None
