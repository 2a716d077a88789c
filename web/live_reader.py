"""What a live match's feed says to one viewer session, read by the client core.

A viewer session (``web.session.ViewerSession``) follows a live match through its feed
(``web.feeds``), which hands it the server's messages as decoded JSON, plus the
spectator's ``connection`` pseudo-messages. ``LiveReader.take`` reads each with an
``agents.client_core.ClientCore`` of its own (the one reader of the server every client
shares), keeps the session's ``Status`` (connection, match, trial, results, last
outcome, end reason, errors) and returns the core's events for the session to draw:
frames (``StateSeen``), a new trial (``TrialStarted``), the welcome (``Joined``), the end
(``MatchOver``). No GUI and no I/O here, so a test drives it with hand-written messages.

The feed's annotations are not read here: a late subscriber is given them merged per
role (``{"type": "annotation", "role": ..., "data": ...}``, no trial or tick), which is
the feed's summary rather than a server message; the session keeps them in its notes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from agents.client_core import (
    ClientCore,
    ClientEvent,
    Joined,
    MatchOver,
    Recorded,
    ServerError,
    SetOver,
    TrialOutcome,
    Unreadable,
)
from web.status_panel import Status, outcome_words


class LiveReader:
    """One session's reading of one live match (a new reader for each match followed)."""

    def __init__(self, status: Status) -> None:
        self.status = status
        self.core = ClientCore("spectator")

    def take(self, m: Mapping[str, Any]) -> list[ClientEvent]:
        """Update the status from ``m``; the core's events of it (none for ``connection``)."""
        st = self.status
        if m.get("type") == "connection":
            st.connection, st.detail = str(m.get("state")), str(m.get("detail", ""))
            return []
        events = self.core.receive_value(dict(m))
        for ev in events:
            if isinstance(ev, Joined):
                match, snap = ev.welcome.match, ev.welcome.snapshot
                st.trials, st.label = match.trials, match.label or st.label
                st.trial = snap.trial
                st.results = list(self.core.results)
            elif isinstance(ev, TrialOutcome):
                st.last_outcome = f"trial {ev.trial + 1}: {outcome_words(dict(ev.detail))}"
            elif isinstance(ev, Recorded | SetOver):
                st.results = list(self.core.results)
            elif isinstance(ev, MatchOver):
                st.end_reason = ev.reason or "ended"
            elif isinstance(ev, ServerError):
                st.detail = f"server error {ev.error.code.value}: {ev.error.message}"
            elif isinstance(ev, Unreadable):
                st.detail = f"unreadable message: {ev.reason}"
        return events

    @property
    def asks_why_it_ended(self) -> bool:
        """The feed ended and no ``match_end`` said why (joined too late, or none came)."""
        return self.status.connection == "ended" and self.status.end_reason is None
