"""The viser match viewer: a spectator of the match server, and a replay scrubber.

``Viewer(base_url, port=8080).start()`` serves a viser page; its GUI panel
chooses a match to follow live (a spectator over the websocket protocol) or a
stored trial to replay (REST), with play, pause, speed and a timeline slider.
Both paths feed the same ``FieldScene`` and d* plot, overlays included. With
no match chosen it follows the server's exhibition match, or else the newest
running match, as soon as there is one.

Threads: the spectator runs on an asyncio loop of its own, replays on a
playback thread, GUI callbacks on viser's pool; ``self._lock`` guards the
shared state and ``close()`` stops them all before the viser server.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import threading
import time
from typing import Any, Literal

import viser

from server.core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from web.archive import Archive, ArchiveError, match_label
from web.dstar_plot import DStarPlot
from web.frames import TraceFrames, frame_from_state_message
from web.overlays import bis_region_table, read_bis_annotation
from web.scene import FieldScene
from web.spectator import Spectator

Mode = Literal["idle", "live", "replay"]
SPEEDS = ("0.25", "0.5", "1", "2", "4")
NONE = "(none)"
PLAYBACK_DT = 0.02
POLL_S = 2.0
STATUS_EVERY_S = 0.2


def geometry_from_dict(d: dict[str, Any]) -> FieldGeometry:
    """The ``welcome.geometry`` dict back to a ``FieldGeometry`` (derived entries ignored)."""
    names = {f.name for f in dataclasses.fields(FieldGeometry)}
    try:
        return FieldGeometry(**{k: float(v) for k, v in d.items() if k in names})
    except (TypeError, ValueError):
        return DEFAULT_GEOMETRY


@dataclasses.dataclass
class LiveStatus:
    match_id: str | None = None
    connection: str = "idle"
    detail: str = ""
    trial: int = 0
    trials: int = 0
    time_left_s: float | None = None
    results: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    last_outcome: str = ""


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
        self.server = viser.ViserServer(
            host=host, port=port, label="Shaping Arena", verbose=verbose
        )
        self.server.gui.configure_theme(control_width="large", dark_mode=False)
        self.geometry = DEFAULT_GEOMETRY
        self.scene = FieldScene(self.server, self.geometry)
        self._lock = threading.RLock()
        self.mode: Mode = "idle"
        self.requested_match = match_id
        self.status = LiveStatus()
        self.paused = False
        self.speed = 1.0
        # Each role's annotations merged within the match (keys sent once stay known).
        self.notes: dict[str, dict[str, Any]] = {}
        self.regions = bis_region_table()
        self.replay: TraceFrames | None = None
        self.replay_index = 0
        self.replay_t = 0.0
        self.frames_shown = 0
        self.states_received = 0
        self.annotations_received = 0
        self._match_ids: dict[str, str] = {}
        self._stop = threading.Event()
        self._loop = asyncio.new_event_loop()
        self._spectator: Spectator | None = None
        self._spectator_stop: asyncio.Event | None = None
        self._status_drawn = 0.0
        self._syncing_slider = False
        self._build_gui()
        self.plot = DStarPlot(self.server, self.geometry)
        self._threads = [
            threading.Thread(target=self._loop.run_forever, name="viewer-ws", daemon=True),
            threading.Thread(target=self._playback, name="viewer-playback", daemon=True),
            threading.Thread(target=self._poll, name="viewer-poll", daemon=True),
        ]

    @property
    def port(self) -> int:
        return self.server.get_port()

    def start(self) -> Viewer:
        for t in self._threads:
            t.start()
        if self.requested_match:
            self.follow(self.requested_match)
        return self

    def close(self) -> None:
        """Stop following, stop the threads, then the viser server (it warns about late writes)."""
        self._stop.set()
        self._stop_spectator()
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

    # --- GUI ----------------------------------------------------------------------

    def _build_gui(self) -> None:
        gui = self.server.gui
        self.status_md = gui.add_markdown("**Shaping Arena viewer**: waiting for a match")
        with gui.add_folder("Match"):
            self.match_dd = gui.add_dropdown("Match", (NONE,), initial_value=NONE)
            self.follow_btn = gui.add_button("Follow live", hint="watch this match as a spectator")
            self.refresh_btn = gui.add_button("Refresh list")
        with gui.add_folder("Replay"):
            self.trial_dd = gui.add_dropdown("Trial", (NONE,), initial_value=NONE)
            self.load_btn = gui.add_button("Load trial", hint="replay a stored trial")
            self.slider = gui.add_slider(
                "Time (s)", min=0.0, max=1.0, step=PLAYBACK_DT, initial_value=0.0
            )
        with gui.add_folder("Playback"):
            self.play_btns = gui.add_button_group("Playback", ("Play", "Pause"))
            self.speed_dd = gui.add_dropdown("Speed", SPEEDS, initial_value="1")
            self.overlay_cb = gui.add_checkbox("BIS overlays", initial_value=True)
        self.match_dd.on_update(lambda _: self._match_chosen())
        self.follow_btn.on_click(lambda _: self._follow_chosen())
        self.refresh_btn.on_click(lambda _: self._refresh_clicked())
        self.load_btn.on_click(lambda _: self._load_chosen())
        self.slider.on_update(lambda _: self._slider_moved())
        self.play_btns.on_click(lambda e: self.set_paused(e.target.value == "Pause"))
        self.speed_dd.on_update(lambda _: self._set_speed(self.speed_dd.value))
        self.overlay_cb.on_update(lambda _: self._redraw_overlay())

    def refresh_matches(self) -> list[dict[str, Any]]:
        try:
            matches = self.archive.matches()
        except ArchiveError as e:
            self._set_detail(str(e))
            return []
        ids = {match_label(m): m["id"] for m in matches[:50]}
        if ids != self._match_ids:
            chosen = self._match_ids.get(self.match_dd.value)
            self._match_ids = ids
            self.match_dd.options = tuple(ids) or (NONE,)
            # Keep the user's choice selected across refreshes, else the followed match.
            keep = [k for k, v in ids.items() if v in (chosen, self.status.match_id)]
            if keep:
                self.match_dd.value = keep[0]  # type: ignore[misc]  # viser's setter, mypy misreads it
        return matches

    def _refresh_clicked(self) -> None:
        self.refresh_matches()

    def _chosen_match(self) -> str | None:
        return self._match_ids.get(self.match_dd.value)

    def _match_chosen(self) -> None:
        mid = self._chosen_match()
        if mid is None:
            return
        try:
            trials = self.archive.trials(mid)
        except ArchiveError as e:
            self._set_detail(str(e))
            return
        opts = tuple(f"{t['index']}: {t.get('outcome', '?')}" for t in trials) or (NONE,)
        self.trial_dd.options = opts

    def _follow_chosen(self) -> None:
        mid = self._chosen_match()
        if mid:
            self.follow(mid)

    def _load_chosen(self) -> None:
        mid = self._chosen_match()
        choice = self.trial_dd.value
        if mid and choice != NONE:
            self.load_replay(mid, int(choice.split(":")[0]))

    def _set_speed(self, text: str) -> None:
        with self._lock:
            self.speed = float(text)

    def set_paused(self, paused: bool) -> None:
        with self._lock:
            self.paused = paused
        self._draw_status(force=True)

    def _slider_moved(self) -> None:
        if self._syncing_slider:
            return
        with self._lock:
            if self.mode == "replay":
                self.paused = True
                self.seek(float(self.slider.value))

    # --- live ---------------------------------------------------------------------

    def follow(self, match_id: str) -> None:
        """Watch ``match_id`` live (stops a replay or another live match)."""
        self._stop_spectator()
        with self._lock:
            self.mode = "live"
            self.paused = False
            self.replay = None
            self.notes.clear()
            self.status = LiveStatus(match_id=match_id, connection="connecting")
        self.plot.clear()
        self.scene.show_overlay(None)
        # Messages of a spectator that was replaced meanwhile are dropped by identity.
        spectator = Spectator(self.base_url, match_id, lambda m: self._on_message(m, spectator))
        stop = asyncio.Event()  # bound to the viewer's loop on first use
        self._spectator, self._spectator_stop = spectator, stop
        asyncio.run_coroutine_threadsafe(spectator.run(stop), self._loop)

    def _stop_spectator(self) -> None:
        stop = self._spectator_stop
        if stop is not None and self._loop.is_running():
            self._loop.call_soon_threadsafe(stop.set)
        self._spectator, self._spectator_stop = None, None

    def _on_message(self, m: dict[str, Any], source: Spectator) -> None:
        kind = m.get("type")
        with self._lock:
            if self.mode != "live" or source is not self._spectator:
                return
            st = self.status
            if kind == "state":
                self._on_state(m)
            elif kind == "connection":
                st.connection, st.detail = str(m.get("state")), str(m.get("detail", ""))
            elif kind == "welcome":
                self._on_welcome(m)
            elif kind == "event":
                self._on_event(m)
            elif kind == "annotation":
                self.annotations_received += 1
                data = m.get("data")
                if isinstance(data, dict):
                    self.notes.setdefault(str(m.get("role")), {}).update(data)
                    self._redraw_overlay()
            elif kind == "error":
                st.detail = f"server error {m.get('code')}: {m.get('message')}"
        self._draw_status(force=kind != "state")

    def _on_state(self, m: dict[str, Any]) -> None:
        try:
            f = frame_from_state_message(m)
        except ValueError as e:
            self.status.detail = f"bad state message: {e}"
            return
        self.states_received += 1
        self.status.trial = int(m.get("trial", self.status.trial))
        self.status.time_left_s = m.get("time_left_s")
        self.plot.add(f.t, f.d_star)
        if not self.paused:
            self.scene.show(f)
            self.frames_shown += 1

    def _on_welcome(self, m: dict[str, Any]) -> None:
        geometry = geometry_from_dict(m.get("geometry") or {})
        if geometry != self.geometry:
            self.geometry = geometry
            self.scene = FieldScene(self.server, geometry)
        match = m.get("match") or {}
        snap = m.get("snapshot") or {}
        self.status.trials = int(match.get("trials", 0))
        self.status.results = list(snap.get("results") or match.get("results") or [])
        self.status.trial = int(snap.get("trial", 0))
        if isinstance(snap.get("state"), dict):
            self._on_state({"tick": snap.get("tick"), "t": snap.get("t"), "state": snap["state"]})

    def _on_event(self, m: dict[str, Any]) -> None:
        st, ev, detail = self.status, m.get("kind"), m.get("detail") or {}
        if ev == "trial_start":
            st.trial = int(detail.get("index", m.get("trial", st.trial)))
            for note in self.notes.values():  # keep what the agent sent once (targets)
                for key in ("region", "region_mean", "sequence", "tactic"):
                    note.pop(key, None)
            self.plot.clear()
            self._redraw_overlay()
        elif ev == "outcome":
            st.last_outcome = (
                f"trial {m.get('trial')}: {detail.get('outcome')} ({detail.get('reason', '')})"
            )
        elif ev == "trial_recorded" and isinstance(detail.get("result"), dict):
            if all(r.get("index") != detail["result"].get("index") for r in st.results):
                st.results.append(detail["result"])
        elif ev == "set_end" and isinstance(detail.get("results"), list):
            st.results = list(detail["results"])
        elif ev == "match_end":
            nxt = detail.get("next_match")
            if isinstance(nxt, str) and nxt:
                threading.Thread(target=self.follow, args=(nxt,), daemon=True).start()

    def _redraw_overlay(self) -> None:
        with self._lock:
            if not self.overlay_cb.value:
                self.scene.show_overlay(None)
                return
            if self.mode == "replay" and self.replay is not None:
                tick = self.replay.frames[self.replay_index].tick
                data = self.replay.merged_note_at(tick, "striker") or self.replay.merged_note_at(
                    tick, "keeper"
                )
            else:
                data = self.notes.get("striker") or self.notes.get("keeper")
            self.scene.show_overlay(
                read_bis_annotation(data, regions=self.regions) if data else None
            )

    # --- replay -------------------------------------------------------------------

    def load_replay(self, match_id: str, index: int) -> None:
        """Replay trial ``index`` of a stored match from its start, paused."""
        try:
            frames = self.archive.trace(match_id, index)
        except ArchiveError as e:
            self._set_detail(str(e))
            return
        if not frames.frames:
            self._set_detail(f"{match_id} trial {index} has no frames")
            return
        self._stop_spectator()
        with self._lock:
            self.mode = "replay"
            self.replay = frames
            self.paused = True
            self.status = LiveStatus(match_id=match_id, connection="replay", trial=index)
            self._syncing_slider = True
            self.slider.max = max(frames.duration_s, PLAYBACK_DT)
            self._syncing_slider = False
            self.seek(0.0)
        self._draw_status(force=True)

    def seek(self, t: float) -> None:
        """Show the replayed trial at time ``t`` (s), overlays and d* curve up to it."""
        with self._lock:
            if self.replay is None:
                return
            self.replay_t = max(0.0, min(t, self.replay.duration_s))
            self.replay_index = self.replay.index_at(self.replay_t)
            f = self.replay.frames[self.replay_index]
            self.scene.show(f)
            self.frames_shown += 1
            self.plot.set_series(*self.replay.d_star_series(self.replay_index))
            self._redraw_overlay()
            self._syncing_slider = True
            self.slider.value = round(self.replay_t, 2)  # type: ignore[misc]  # as above
            self._syncing_slider = False

    def _playback(self) -> None:
        while not self._stop.wait(PLAYBACK_DT):
            with self._lock:
                if self.mode != "replay" or self.paused or self.replay is None:
                    continue
                if self.replay_t >= self.replay.duration_s:
                    self.paused = True
                    continue
                self.seek(self.replay_t + PLAYBACK_DT * self.speed)
            self._draw_status()

    # --- background ---------------------------------------------------------------

    def _poll(self) -> None:
        """Keeps the match list fresh and starts following when there is something to watch."""
        while not self._stop.is_set():
            matches = self.refresh_matches()
            if self.mode == "idle" and not self.requested_match:
                target = self.archive.exhibition() or next(
                    (m["id"] for m in matches if m.get("status") in ("running", "waiting")), None
                )
                if target:
                    self.follow(target)
            self._stop.wait(POLL_S)

    def _set_detail(self, text: str) -> None:
        with self._lock:
            self.status.detail = text
        self._draw_status(force=True)

    def _draw_status(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._status_drawn < STATUS_EVERY_S:
            return
        self._status_drawn = now
        with self._lock:
            self.status_md.content = status_markdown(self)


def status_markdown(v: Viewer) -> str:
    st = v.status
    goals = sum(1 for r in st.results if r.get("outcome") == "goal")
    lines = [f"**{st.match_id or 'no match'}** · {v.mode}{' · paused' if v.paused else ''}"]
    if v.mode == "replay" and v.replay is not None:
        lines.append(f"trial {st.trial} · t = {v.replay_t:.2f} / {v.replay.duration_s:.2f} s")
    elif v.mode == "live":
        left = "-" if st.time_left_s is None else f"{float(st.time_left_s):.1f} s"
        lines.append(
            f"trial {st.trial + 1} of {st.trials or '?'} · time left {left} · "
            f"score {goals} goals in {len(st.results)}"
        )
        rtt = v._spectator.rtt_s if v._spectator else None
        lines.append(
            f"connection: {st.connection}" + (f" · rtt {rtt * 1000:.0f} ms" if rtt else "")
        )
    if st.last_outcome:
        lines.append(f"last: {st.last_outcome}")
    if st.detail and st.connection not in ("connected",):
        lines.append(f"_{st.detail[:160]}_")
    return "  \n".join(lines)
