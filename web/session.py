"""One browser's view in the viser viewer: its own match, time, speed, scene, plots and GUI.

``ViewerSession(viewer, client)`` is made when a browser connects (viser's
``on_client_connect``) and closed when it leaves; everything it draws goes
through ``client.scene`` and ``client.gui``, so two people watching never
share a slider, a speed or a camera. What it shows (idle, live or replay, the frame
on screen, play or pause, the speed) is its ``Playback`` (``web/playback.py``, pure:
tested without viser); this module is the GUI around it and draws what it says.

Live, a session watches a running match through the viewer's feed of it (one
spectator connection per match, shared by the browsers on it: ``web/feeds.py``);
replay, a stored trial from the REST API. Unless a match was pinned (chosen in the
list, or ``arena view --match``), a live session moves on to the newest live match
when the one it follows ends. What the live feed's messages mean is read by
``web.live_reader`` (the client core of ``agents.client_core``).
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING, Any

import viser

from agents.client_core import Joined, MatchOver, StateSeen, TrialStarted
from arena_core.geometry import FieldGeometry
from web.archive import ArchiveError
from web.camera import place_camera
from web.controls import Controls
from web.feeds import Notes, Subscription
from web.frames import (
    actions_from_state_message,
    frame_from_state_message,
)
from web.live_reader import LiveReader
from web.overlays import read_bis_annotation
from web.playback import Playback
from web.plots import TrialPlots
from web.scene import FieldScene
from web.status_panel import Status, outcome_words, status_markdown
from web.timeline import Timeline

if TYPE_CHECKING:
    from web.viewer import Viewer

STATUS_EVERY_S = 0.2
TRAILS_EVERY_S = 0.1
PLOT_PANEL_PX = 330


class ViewerSession:
    def __init__(self, viewer: Viewer, client: viser.ClientHandle) -> None:
        self.viewer = viewer
        self.client = client
        self.lock = threading.RLock()
        self.playback = Playback()  # what is shown: mode, frames, time, speed
        self.status = Status()
        self.notes = Notes()  # a live match's annotations (bounded)
        self.frames_shown = 0
        self.states_received = 0
        self.sub: Subscription | None = None  # the live match's feed
        self.reader = LiveReader(self.status)  # what the feed's messages mean
        self._status_drawn = 0.0
        self._trails_drawn = 0.0
        self._slider_drawn = 0.0
        self.geometry: FieldGeometry = viewer.geometry
        self.scene = FieldScene(client, self.geometry)
        self.controls = Controls(self, client.gui)
        # The plots in a window of their own, docked left, so they stay in view beside the
        # scene while the control panel scrolls (the person can move or minimise it).
        self.plot_panel = client.gui.add_panel()
        with self.plot_panel.add_tab("Plots"):
            self.plots = TrialPlots(client.gui, self.geometry.dive_reach)
        self.plot_panel.dock_left()
        self.plot_panel.set_width(PLOT_PANEL_PX)
        # The controls docked right, so the scene in between is not covered by either.
        client.gui.main_panel.dock_right()
        self.controls.update_matches(viewer.match_list())

    def camera(self, view: str) -> None:
        place_camera(self.client.camera, self.geometry, view)

    # --- time ---------------------------------------------------------------------

    def set_speed(self, speed: float) -> None:
        with self.lock:
            self.playback.speed = speed
            self.controls.show_speed(speed)
        self.draw_status(force=True)

    def toggle_play(self) -> None:
        with self.lock:
            self._show_at(self.playback.toggle())
        self.draw_status(force=True)

    def step(self, ticks: int) -> None:
        """Pause and move ``ticks`` control ticks (one frame each) back or forward."""
        with self.lock:
            shown = self.playback.step(ticks)
            if shown is None:  # no frames yet
                return
            self._show(*shown)
        self.draw_status(force=True)

    def seek(self, t: float) -> None:
        """Show the frame at time ``t`` (s) of the trial on screen."""
        with self.lock:
            shown = self.playback.seek(t)
            if shown is None:  # no frames yet
                return
            self._show(*shown)
        self.draw_status(force=True)

    def advance(self, dt: float) -> None:
        """The playback thread's tick: a playing replay moves on by ``dt`` times the speed."""
        with self.lock:
            pb = self.playback
            if pb.mode != "replay" or not pb.playing or not pb.timeline.frames:
                return
            self._show_at(pb.advance(dt))
        self.draw_status()

    def _show_at(self, shown: tuple[int, float | None] | None) -> None:
        if shown is not None:
            self._show(*shown)

    def _show(self, index: int, t: float | None = None, live: bool = False) -> None:
        """Put frame ``index`` on screen: scene, trails, plots, overlays, time controls."""
        pb = self.playback
        tl = pb.timeline
        f = pb.show(index, t)
        self.scene.show(f)
        self.frames_shown += 1
        now = time.monotonic() if live else None
        self.draw_trails(force=not live)
        self.plots.draw(tl.frames, tl.actions, tl.estimates, index, now)
        if pb.mode == "replay":
            self.redraw_overlay()
        if now is None or now - self._slider_drawn >= STATUS_EVERY_S:
            self._slider_drawn = now or 0.0
            self.controls.show_time(tl.duration_s, f.t)

    def draw_trails(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._trails_drawn < TRAILS_EVERY_S:
            return
        self._trails_drawn = now
        with self.lock:
            pb = self.playback
            frames = pb.timeline.frames[: pb.index + 1] if self.controls.trails_cb.value else None
            self.scene.show_trails(frames)

    # --- live ---------------------------------------------------------------------

    def follow_live(self) -> None:
        """Unpin and follow the newest live match (the exhibition first)."""
        target = self.viewer.live_target()
        with self.lock:
            self.playback.pinned = False
        if target is None:
            self.set_detail("no live match right now: following the next one that starts")
            with self.lock:
                self._stop_spectator()
                self.playback.stop()
            return
        self.follow(target)

    def follow(self, match_id: str, pinned: bool | None = None) -> None:
        """Watch ``match_id`` live (stops a replay or another live match)."""
        with self.lock:
            self._stop_spectator()
            self.playback.start_live(pinned)
            self.notes.clear()
            info = next((m for m in self.viewer.match_list() if m.get("id") == match_id), {})
            self.status = Status(
                match_id=match_id, label=str(info.get("label") or ""), connection="connecting"
            )
            self.reader = LiveReader(self.status)
            self.plots.clear()
            self.scene.show_trails(None)
            self.scene.show_overlay(None)
            self.sub = self.viewer.subscribe(match_id, self._on_message)
        self.draw_status(force=True)

    def _stop_spectator(self) -> None:
        if self.sub is not None:
            self.viewer.unsubscribe(self.sub)
        self.sub = None

    @property
    def live_over(self) -> bool:
        return self.playback.mode == "live" and self.status.connection in ("ended", "failed")

    def _on_message(self, m: dict[str, Any], source: Subscription) -> None:
        kind = m.get("type")
        nxt: str | None = None
        ask_why = False
        with self.lock:
            if self.playback.mode != "live" or source is not self.sub:
                return  # a subscription that was replaced meanwhile
            if kind == "annotation":  # the server's, or the feed's merged ones (web.live_reader)
                if self.notes.update(m.get("role"), m.get("data")):
                    self.redraw_overlay()
                events = []
            else:
                events = self.reader.take(m)
                ask_why = kind == "connection" and self.reader.asks_why_it_ended
            for ev in events:
                if isinstance(ev, StateSeen):
                    self._on_state(m)
                elif isinstance(ev, Joined):
                    self._on_welcome(m)
                elif isinstance(ev, TrialStarted) and not ev.joined_mid_trial:
                    self._new_trial(ev.trial)  # (a welcome's trial: its snapshot's state)
                elif isinstance(ev, MatchOver):
                    nxt = ev.next_match
        if ask_why:  # joined too late for match_end (or it never came): the records say why
            threading.Thread(target=self._read_end_reason, args=(source,), daemon=True).start()
        self.draw_status(force=kind != "state")
        if nxt and not self.playback.pinned:
            # Off this (the viewer loop's) thread: following subscribes anew.
            threading.Thread(target=self.follow, args=(nxt,), daemon=True).start()

    def _read_end_reason(self, source: Subscription) -> None:
        try:
            info = self.viewer.archive.match(source.match_id)
        except ArchiveError as e:
            self.set_detail(str(e))
            return
        with self.lock:
            if source is not self.sub:
                return
            self.status.end_reason = info.get("end_reason") or self.status.end_reason
            self.status.results = list(info.get("results") or self.status.results)
            self.status.trials = int(info.get("trials") or self.status.trials)
        self.draw_status(force=True)

    def _on_state(self, m: dict[str, Any]) -> None:
        try:
            f = frame_from_state_message(m)
        except ValueError as e:
            self.status.detail = f"bad state message: {e}"
            return
        self.states_received += 1
        pb = self.playback
        trial = int(m.get("trial", self.status.trial))
        if pb.is_new_trial(trial, self.status.trial, f):
            self._new_trial(trial)
        self.status.time_left_s = m.get("time_left_s")
        newest = pb.add_live(f, actions_from_state_message(m))
        if newest is not None:
            self._show(newest, live=True)
        else:  # paused: the plots still grow, the scene stays where the person put it
            tl = pb.timeline
            self.plots.draw(tl.frames, tl.actions, tl.estimates, pb.index, time.monotonic())

    def _new_trial(self, trial: int) -> None:
        self.status.trial = trial
        self.playback.new_trial()
        self.notes.new_trial()  # keeps what the agent sent once (targets)
        self.plots.clear()
        self.scene.show_trails(None)
        self.redraw_overlay()

    def _on_welcome(self, m: dict[str, Any]) -> None:
        """The welcome's snapshot state, as a frame (its status: ``LiveReader``)."""
        snap = m.get("snapshot") or {}
        if isinstance(snap.get("state"), dict):
            self._on_state(
                {
                    "trial": snap.get("trial"),
                    "tick": snap.get("tick"),
                    "t": snap.get("t"),
                    "time_left_s": snap.get("time_left_s"),
                    "state": snap["state"],
                }
            )

    def redraw_overlay(self) -> None:
        with self.lock:
            if not self.controls.overlay_cb.value:
                self.scene.show_overlay(None)
                return
            pb = self.playback
            notes = pb.timeline.notes
            if pb.mode == "replay" and notes is not None and pb.timeline.frames:
                tick = pb.timeline.frames[pb.index].tick
                data = notes.merged_note_at(tick, "striker") or notes.merged_note_at(tick, "keeper")
            else:
                data = self.notes.get("striker") or self.notes.get("keeper")
            regions = self.viewer.regions
            self.scene.show_overlay(read_bis_annotation(data, regions=regions) if data else None)

    # --- replay -------------------------------------------------------------------

    def load_replay(self, match_id: str, index: int, pinned: bool = True) -> None:
        """Replay trial ``index`` (0-based) of a stored match from its start, paused."""
        try:
            tf = self.viewer.archive.trace(match_id, index)
        except ArchiveError as e:
            self.set_detail(str(e))
            return
        if not tf.frames:
            self.set_detail(f"{match_id} trial {index + 1} has no frames")
            return
        info = next((m for m in self.viewer.match_list() if m.get("id") == match_id), {})
        with self.lock:
            self._stop_spectator()
            self.playback.start_replay(Timeline.of_trace(tf), pinned)
            self.status = Status(
                match_id=match_id,
                label=str(info.get("label") or ""),
                connection="replay",
                trial=index,
                trials=int(info.get("trials") or 0),
                results=list(info.get("results") or []),
                end_reason=info.get("end_reason"),
            )
            outcome = next((e for e in tf.events if e.get("kind") == "outcome"), None)
            if outcome is not None:
                st = self.status
                st.last_outcome = f"trial {index + 1}: {outcome_words(outcome.get('detail') or {})}"
            self._show(0)
        self.draw_status(force=True)

    # --- status -------------------------------------------------------------------

    def set_detail(self, text: str) -> None:
        with self.lock:
            self.status.detail = text
        self.draw_status(force=True)

    def draw_status(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._status_drawn < STATUS_EVERY_S:
            return
        self._status_drawn = now
        with self.lock:
            text = status_markdown(self)
            md = self.controls.status_md
            if md.content != text:
                md.content = text

    def close(self) -> None:
        with self.lock:
            self._stop_spectator()
            self.playback.stop()
