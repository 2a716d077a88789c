"""Stored matches and trials over the server's REST API (docs/protocol.md, section 2).

The viewer's replays read the match list, a match's trials and one trial's
trace from here; every call raises ``ArchiveError`` with a one-line reason
(server down, unknown match, malformed answer) so a GUI callback can show it.
"""

from __future__ import annotations

from typing import Any

import httpx

from web.frames import TraceFrames, frames_from_trace


class ArchiveError(Exception):
    pass


class Archive:
    def __init__(self, base_url: str, timeout_s: float = 5.0) -> None:
        self.base_url = base_url.rstrip("/")
        self._http = httpx.Client(base_url=self.base_url, timeout=timeout_s)

    def close(self) -> None:
        self._http.close()

    def _get(self, path: str) -> Any:
        try:
            r = self._http.get(path)
        except httpx.HTTPError as e:
            raise ArchiveError(f"cannot reach {self.base_url}: {type(e).__name__}") from None
        if r.status_code != 200:
            try:
                detail = r.json().get("detail", r.text)
            except ValueError:
                detail = r.text
            raise ArchiveError(f"GET {path}: {r.status_code} {str(detail)[:200]}")
        try:
            return r.json()
        except ValueError:
            raise ArchiveError(f"GET {path}: the answer is not JSON") from None

    def matches(self) -> list[dict[str, Any]]:
        """``MatchInfo`` of every match, newest first."""
        data = self._get("/api/matches")
        if not isinstance(data, list):
            raise ArchiveError("GET /api/matches: expected a list")
        return [m for m in data if isinstance(m, dict) and isinstance(m.get("id"), str)]

    def match(self, match_id: str) -> dict[str, Any]:
        """One match's ``MatchInfo`` (``end_reason`` says why an ended match ended)."""
        data = self._get(f"/api/matches/{match_id}")
        if not isinstance(data, dict):
            raise ArchiveError(f"GET /api/matches/{match_id}: expected an object")
        return data

    def trials(self, match_id: str) -> list[dict[str, Any]]:
        data = self._get(f"/api/matches/{match_id}/trials")
        if not isinstance(data, list):
            raise ArchiveError("trials: expected a list")
        return [t for t in data if isinstance(t, dict) and isinstance(t.get("index"), int)]

    def trace(self, match_id: str, index: int) -> TraceFrames:
        data = self._get(f"/api/matches/{match_id}/trials/{index}/trace")
        try:
            return frames_from_trace(data["trace"])
        except (KeyError, TypeError, ValueError) as e:
            raise ArchiveError(f"trace of {match_id} trial {index}: {e}") from None

    def exhibition(self) -> str | None:
        """The running exhibition match, if the server has one."""
        try:
            data = self._get("/api/exhibition")
        except ArchiveError:
            return None
        mid = data.get("match_id") if isinstance(data, dict) else None
        return mid if isinstance(mid, str) else None


def match_label(m: dict[str, Any]) -> str:
    """One short line for a match in a list: id, label, seats, status and score.

    Long agent names and labels are cut so the line fits the viewer's drop-down.
    """
    seats = m.get("seats") or {}

    def cut(text: str, n: int) -> str:
        return text if len(text) <= n else text[: n - 1] + "…"

    def seat(role: str) -> str:
        s = seats.get(role) or {}
        return cut(str(s.get("agent") or s.get("kind") or "?"), 14)

    results = m.get("results") or []
    goals = sum(1 for r in results if isinstance(r, dict) and r.get("outcome") == "goal")
    label = f" {cut(str(m['label']), 20)}" if m.get("label") else ""
    return (
        f"{m.get('id')}{label}: {seat('striker')} v {seat('keeper')} "
        f"({m.get('status', '?')}, {goals} of {len(results)} scored)"
    )
