"""Where a match is: the one parser of server and match URLs for every client.

    parse_match_url("ws://127.0.0.1:8000/ws/matches/m_1")   # the match's websocket
    parse_match_url("http://host:8000/matches/m_1")         # a page of the match
    parse_match_url("http://host:8000/api/matches/m_1")     # its REST resource
    parse_match_url("http://host:8000")                     # the server: no match
    parse_match_url("http://host/arena", base=True)         # a server under a path

each give a ``MatchAddress``: the server's http(s) and ws(s) bases, the path the server
is mounted under (``prefix``, empty but behind a proxy) and the match id, if the URL
names one. Bad URLs raise ``ValueError`` with the reason and the form to use. The
agent client (``agents.client``), ``arena teleop`` (``teleop.pad_client``) and the
viewer's spectator (``web.spectator``) read their URLs here.
"""

from __future__ import annotations

import urllib.parse
from dataclasses import dataclass

_SCHEMES = {"http": ("http", "ws"), "https": ("https", "wss"), "ws": ("http", "ws")}
_SCHEMES["wss"] = _SCHEMES["https"]


@dataclass(frozen=True, slots=True)
class MatchAddress:
    """Where the server is, and which match (None: the URL named none)."""

    http_base: str
    ws_base: str
    match_id: str | None
    prefix: str = ""  # the path the server is mounted under: "" or "/arena"

    def ws_url(self, match_id: str | None = None) -> str:
        """The websocket URL of ``match_id`` (default: the match the URL named)."""
        mid = match_id if match_id is not None else self.match_id
        if mid is None:
            raise ValueError(f"{self.http_base}{self.prefix} names no match")
        return f"{self.ws_base}{self.prefix}/ws/matches/{urllib.parse.quote(mid)}"

    def api_url(self, path: str) -> str:
        """``path`` (starting with /api/) on this server, over http(s)."""
        return f"{self.http_base}{self.prefix}{path}"


def parse_match_url(url: str, *, base: bool = False) -> MatchAddress:
    """A ``MatchAddress`` from a match's ws://, page or REST URL, or a server's base URL.

    ``base``: the URL is the server's own (its path, if any, is where the server is
    mounted; no match is read from it). Otherwise a path must name a match
    (``.../matches/ID``) or be empty.
    """
    u = urllib.parse.urlsplit(url.strip())
    if u.scheme not in _SCHEMES or not u.netloc:
        raise ValueError(f"not a server URL: {url!r} (use http://HOST:PORT[/ws/matches/ID])")
    http, ws = _SCHEMES[u.scheme]
    parts = [p for p in u.path.split("/") if p]
    hosts = f"{http}://{u.netloc}", f"{ws}://{u.netloc}"
    if base:
        return MatchAddress(*hosts, None, "".join(f"/{p}" for p in parts))
    if "matches" not in parts:
        if parts:
            raise ValueError(f"URL path {u.path!r} names no match (expected .../matches/ID)")
        return MatchAddress(*hosts, None)
    i = parts.index("matches")
    if i + 1 >= len(parts):
        raise ValueError(f"no match id after /matches/ in {url!r}")
    before = parts[:i]
    if before and before[-1] in ("ws", "api"):
        before = before[:-1]
    prefix = "".join(f"/{p}" for p in before)
    return MatchAddress(*hosts, urllib.parse.unquote(parts[i + 1]), prefix)
