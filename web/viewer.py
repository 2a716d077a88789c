"""The viser match viewer: a spectator of the match server, and a replay scrubber.

``Viewer(base_url, port=8080).start()`` serves a viser page. Every browser that
opens it gets a ``ViewerSession`` (web/session.py) of its own: its own match, time,
speed, scene, plots and GUI, built with viser's per-client handles. The viewer
itself holds what they share: the REST archive, the match list (polled every
``POLL_S``), the playback thread, and the spectators (``web/feeds.py``): one
connection per match, whatever the number of browsers watching it, on the
viewer's event loop.
A session that follows no pinned match follows the server's exhibition, else
the newest running match, and moves on when its match ends.

Threads: feeds (and their subscriptions) on the viewer's asyncio loop, replays on the playback
thread, GUI callbacks on viser's pool, the match list on the poll thread; each
session's lock guards its state, ``close()`` stops them all before viser.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import threading
from collections.abc import Callable
from typing import Any

import viser

from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from web.archive import Archive, ArchiveError
from web.camera import place_camera
from web.feeds import Feed, Message, Subscription
from web.overlays import bis_region_table
from web.session import ViewerSession

PLAYBACK_DT = 0.02
POLL_S = 2.0


def geometry_from_dict(d: dict[str, Any]) -> FieldGeometry:
    """The ``welcome.geometry`` dict back to a ``FieldGeometry`` (derived entries ignored)."""
    names = {f.name for f in dataclasses.fields(FieldGeometry)}
    try:
        return FieldGeometry(**{k: float(v) for k, v in d.items() if k in names})
    except (TypeError, ValueError):
        return DEFAULT_GEOMETRY


class Viewer:
    def __init__(
        self,
        base_url: str,
        host: str = "127.0.0.1",
        port: int = 8080,
        match_id: str | None = None,
        verbose: bool = False,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.archive = Archive(self.base_url)
        self.geometry = DEFAULT_GEOMETRY
        self.requested_match = match_id
        self.regions = bis_region_table()
        self.sessions: dict[int, ViewerSession] = {}
        self.feeds: dict[str, Feed] = {}  # the live one of each match (the loop's)
        self.playback_ticks = 0  # rounds of the playback thread (tests wait on it)
        self._lock = threading.RLock()
        self._matches: list[dict[str, Any]] = []
        self._exhibition: str | None = None
        self._stop = threading.Event()
        self._loop = asyncio.new_event_loop()
        self.server = viser.ViserServer(
            host=host, port=port, label="Shaping Arena", verbose=verbose
        )
        self.server.gui.configure_theme(control_width="large", dark_mode=False)
        # Every browser starts behind the striker; the Camera buttons move only its own view.
        place_camera(self.server.initial_camera, self.geometry, "behind")
        self.server.on_client_connect(self._connected)
        self.server.on_client_disconnect(self._disconnected)
        self._threads = [
            threading.Thread(target=self._loop.run_forever, name="viewer-ws", daemon=True),
            threading.Thread(target=self._playback, name="viewer-playback", daemon=True),
            threading.Thread(target=self._poll, name="viewer-poll", daemon=True),
        ]

    @property
    def port(self) -> int:
        return self.server.get_port()

    def start(self) -> Viewer:
        self.refresh()
        for t in self._threads:
            t.start()
        return self

    def close(self) -> None:
        """Stop every session, the threads, then the viser server (it warns about late writes)."""
        self._stop.set()
        with self._lock:
            sessions = list(self.sessions.values())
            self.sessions.clear()
        for s in sessions:
            s.close()
        if self._loop.is_running():

            async def cancel_all() -> None:
                tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
                for t in tasks:
                    t.cancel()
                await asyncio.gather(*tasks, return_exceptions=True)

            with contextlib.suppress(Exception):
                asyncio.run_coroutine_threadsafe(cancel_all(), self._loop).result(5)
            self._loop.call_soon_threadsafe(self._loop.stop)
        for t in self._threads:
            if t.is_alive():
                t.join(timeout=5)
        if not self._loop.is_running():
            self._loop.close()
        self.archive.close()
        self.server.stop()

    # --- browsers -----------------------------------------------------------------

    def _connected(self, client: viser.ClientHandle) -> None:
        session = ViewerSession(self, client)
        with self._lock:
            if self._stop.is_set():
                return
            self.sessions[client.client_id] = session
        if self.requested_match:
            session.follow(self.requested_match, pinned=True)
        else:
            target = self.live_target()
            if target:
                session.follow(target)

    def _disconnected(self, client: viser.ClientHandle) -> None:
        with self._lock:
            session = self.sessions.pop(client.client_id, None)
        if session is not None:
            session.close()

    def session_list(self) -> list[ViewerSession]:
        with self._lock:
            return list(self.sessions.values())

    # --- spectators: one feed a match (on the viewer's loop) ----------------------

    def subscribe(
        self, match_id: str, on_message: Callable[[Message, Subscription], None]
    ) -> Subscription:
        """From any thread: ``on_message`` gets ``match_id``'s messages, on the viewer's loop.

        The match's feed is joined if one runs, else started; end with ``unsubscribe``.
        """
        sub = Subscription(match_id, on_message)
        self._on_loop(self._subscribe, sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        sub.cancelled = True
        self._on_loop(self._unsubscribe, sub)

    def _on_loop(self, fn: Callable[[Subscription], None], sub: Subscription) -> None:
        if not self._loop.is_closed():
            with contextlib.suppress(RuntimeError):  # closed meanwhile
                self._loop.call_soon_threadsafe(fn, sub)

    def _subscribe(self, sub: Subscription) -> None:
        if sub.cancelled or self._stop.is_set():
            return
        feed = self.feeds.get(sub.match_id)
        if feed is None or feed.done:
            feed = self.feeds[sub.match_id] = Feed(self.base_url, sub.match_id)
            self._loop.create_task(self._run_feed(feed))
        feed.subscribe(sub)

    async def _run_feed(self, feed: Feed) -> None:
        try:
            await feed.run()
        finally:
            if self.feeds.get(feed.match_id) is feed:
                del self.feeds[feed.match_id]

    def _unsubscribe(self, sub: Subscription) -> None:
        feed = sub.feed
        if feed is None:
            return
        feed.unsubscribe(sub)
        if not feed.subscriptions:  # the last browser left: the connection goes
            feed.stop.set()
            if self.feeds.get(feed.match_id) is feed:
                del self.feeds[feed.match_id]

    def feed_count(self) -> int:
        """Open spectator connections to the server."""
        return sum(1 for f in list(self.feeds.values()) if not f.done)

    # --- the shared match list ----------------------------------------------------

    def match_list(self) -> list[dict[str, Any]]:
        with self._lock:
            return list(self._matches)

    def live_target(self) -> str | None:
        """What "live" means: the exhibition match, else the newest running (or waiting) one."""
        with self._lock:
            if self._exhibition:
                return self._exhibition
            return next(
                (m["id"] for m in self._matches if m.get("status") in ("running", "waiting")),
                None,
            )

    def refresh(self) -> None:
        try:
            matches = self.archive.matches()
        except ArchiveError as e:
            for s in self.session_list():
                s.set_detail(str(e))
            return
        exhibition = self.archive.exhibition()
        with self._lock:
            self._matches = matches
            self._exhibition = exhibition

    def _poll(self) -> None:
        """Keeps the match list fresh; unpinned sessions with nothing live go to the live target."""
        while not self._stop.wait(POLL_S):
            self.refresh()
            matches, target = self.match_list(), self.live_target()
            for s in self.session_list():
                s.controls.update_matches(matches)
                idle = s.playback.mode == "idle" or s.live_over
                if not s.playback.pinned and idle and target and target != s.status.match_id:
                    s.follow(target)

    def _playback(self) -> None:
        while not self._stop.wait(PLAYBACK_DT):
            for s in self.session_list():
                s.advance(PLAYBACK_DT)
            self.playback_ticks += 1
