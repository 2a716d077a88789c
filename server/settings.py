"""Start-up settings of the match server (``arena serve`` fills them from its flags)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from agents.bis.templates import TemplateFile

CHECKOUT = Path(__file__).resolve().parents[1]
DEFAULT_DB = CHECKOUT / "data" / "arena.sqlite3"
DEFAULT_STATIC = CHECKOUT / "web" / "static"


@dataclass(frozen=True, slots=True)
class ServerSettings:
    db_path: Path = DEFAULT_DB
    admin_token: str | None = None  # None: create/end are open (the server binds 127.0.0.1)
    static_dir: Path | None = DEFAULT_STATIC
    grace_s: float = 10.0  # a dropped player keeps its seat this long
    hold_s: float = 0.25  # realtime: an input is held this long, then neutral
    max_connections: int = 1024  # websocket connections, the whole server
    max_connections_per_match: int = 256
    max_inputs_per_tick: int = 8  # per seat, inputs (and annotations) between two ticks
    max_pings_per_s: float = 20.0
    max_errors: int = 50  # errors on one connection before it is closed
    outbox_limit: int = 1024  # queued messages per client before it counts as not reading
    allowed_origins: tuple[str, ...] = ()  # besides the server's own origin
    exhibition: bool = False  # keep an agent-vs-agent match running for visitors
    exhibition_striker: str | None = None  # None: bis if registered, else feint
    exhibition_keeper: str = "hag"
    exhibition_trials: int = 5
    ended_match_linger_s: float = 60.0  # an ended match stays in memory this long
    # arena serve --templates: BIS seats play from the first; a seat spec may name another
    template_files: tuple[TemplateFile, ...] = ()
    viewer_url: str | None = None  # the 3D viewer's address, for the lobby's link to it
