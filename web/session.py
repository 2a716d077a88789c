"""One browser's view in the viser viewer: its own match, time, speed, scene, plots and GUI.

``Session(viewer, client)`` is made when a browser connects (viser's
``on_client_connect``) and closed when it leaves; everything it draws goes
through ``client.scene`` and ``client.gui``, so two people watching never
share a slider, a speed or a camera. A session is in one of three modes:

- ``idle``: nothing to show yet;
- ``live``: watching a running match through the viewer's feed of it (one
  spectator connection per match, shared by the browsers on it:
  ``web/feeds.py``); the frames of the current trial are kept (its last
  ``MAX_LIVE_FRAMES``), so a paused live view can step and seek within them and
  Play returns to the newest frame;
- ``replay``: a stored trial from the REST API, played at the session's speed.

Unless a match was pinned (chosen in the list, or ``arena view --match``), a
live session moves on to the newest live match when the one it follows ends.
What the live feed's messages mean is read by ``web.live_reader`` (the client core of
``agents.client_core``); this module draws it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Literal

import viser

from agents.client_core import Joined, MatchOver, StateSeen, TrialStarted
from arena_core.geometry import FieldGeometry
from web.archive import ArchiveError, match_label
from web.camera import place_camera
from web.feeds import Notes, Subscription
from web.frames import (
    actions_from_state_message,
    frame_from_state_message,
)
from web.live_reader import LiveReader
from web.overlays import read_bis_annotation
from web.plots import TrialPlots
from web.scene import OVERLAY_PARTS, FieldScene
from web.status_panel import Status, outcome_words, status_markdown
from web.timeline import Timeline

if TYPE_CHECKING:
    from web.viewer import Viewer

Mode = Literal["idle", "live", "replay"]
SPEEDS = ("0.25", "0.5", "1", "2", "4")
NONE = "(none)"
STATUS_EVERY_S = 0.2
TRAILS_EVERY_S = 0.1
PLOT_PANEL_PX = 330


class Session:
    def __init__(self, viewer: Viewer, client: viser.ClientHandle) -> None:
        self.viewer = viewer
        self.client = client
        self.lock = threading.RLock()
        self.mode: Mode = "idle"
        self.pinned = False
        self.status = Status()
        self.timeline = Timeline()
        self.index = 0  # the frame shown
        self.playing = True  # live: following the newest frame; replay: playing
        self.speed = 1.0
        self.replay_t = 0.0
        self.notes = Notes()  # a live match's annotations (bounded)
        self.frames_shown = 0
        self.states_received = 0
        self.sub: Subscription | None = None  # the live match's feed
        self.reader = LiveReader(self.status)  # what the feed's messages mean
        self._status_drawn = 0.0
        self._trails_drawn = 0.0
        self._slider_drawn = 0.0
        self._syncing = False
        self._match_ids: dict[str, str] = {}
        self.geometry: FieldGeometry = viewer.geometry
        self.scene = FieldScene(client, self.geometry)
        self._build_gui()
        # The plots in a window of their own, docked left, so they stay in view beside the
        # scene while the control panel scrolls (the person can move or minimise it).
        self.plot_panel = client.gui.add_panel()
        with self.plot_panel.add_tab("Plots"):
            self.plots = TrialPlots(client.gui, self.geometry.dive_reach)
        self.plot_panel.dock_left()
        self.plot_panel.set_width(PLOT_PANEL_PX)
        # The controls docked right, so the scene in between is not covered by either.
        client.gui.main_panel.dock_right()
        self.update_matches(viewer.match_list())

    # --- GUI ----------------------------------------------------------------------

    def _build_gui(self) -> None:
        gui = self.client.gui
        self.status_md = gui.add_markdown("**Shaping Arena viewer**: waiting for a match")
        with gui.add_folder("Match"):
            self.follow_btn = gui.add_button(
                "Follow live (F)", hint="the newest live match, and the next one when it ends"
            )
            self.match_dd = gui.add_dropdown("Match", (NONE,), initial_value=NONE)
            self.watch_btn = gui.add_button(
                "Watch this match", hint="pin the chosen match: live if running, else a replay"
            )
            self.trial_dd = gui.add_dropdown("Trial", (NONE,), initial_value=NONE)
            self.load_btn = gui.add_button("Replay this trial", hint="a stored trial, paused")
        with gui.add_folder("Time"):
            self.slider = gui.add_slider("Time (s)", min=0.0, max=1.0, step=0.02, initial_value=0.0)
            self.time_in = gui.add_number("Go to (s)", initial_value=0.0, min=0.0, step=0.02)
            self.step_btns = gui.add_button_group("Step", ("◀ tick", "Play/Pause", "tick ▶"))
            self.speed_dd = gui.add_dropdown("Speed", SPEEDS, initial_value="1")
            gui.add_markdown(
                "_Keys: Space play/pause · ← → or J L one tick · 1-5 speed · F follow live · "
                "T top view · B behind the striker_"
            )
        with gui.add_folder("Show"):
            self.overlay_cb = gui.add_checkbox("BIS overlays", initial_value=True)
            self.part_cbs = {
                key: gui.add_checkbox(f"· {label}", initial_value=True)
                for key, label in OVERLAY_PARTS.items()
            }
            self.blocking_cb = gui.add_checkbox("Blocking point and d*", initial_value=True)
            self.trails_cb = gui.add_checkbox("Trails", initial_value=True)
            self.camera_btns = gui.add_button_group("Camera", ("Behind the striker", "Top"))
        self.follow_btn.on_click(lambda _: self.follow_live())
        self.match_dd.on_update(lambda _: self._match_chosen())
        self.watch_btn.on_click(lambda _: self._watch_chosen())
        self.load_btn.on_click(lambda _: self._load_chosen())
        self.slider.on_update(lambda _: self._slider_moved())
        self.time_in.on_update(lambda _: self._time_typed())
        self.step_btns.on_click(lambda e: self._step_clicked(str(e.target.value)))
        self.speed_dd.on_update(lambda _: self.set_speed(float(self.speed_dd.value)))
        self.overlay_cb.on_update(lambda _: self._redraw_overlay())
        for cb in self.part_cbs.values():
            cb.on_update(lambda _: self._parts_changed())
        self.blocking_cb.on_update(
            lambda _: self.scene.set_blocking_visible(self.blocking_cb.value)
        )
        self.trails_cb.on_update(lambda _: self._draw_trails(force=True))
        self.camera_btns.on_click(
            lambda e: self.camera("top" if e.target.value == "Top" else "behind")
        )
        keys: list[tuple[str, Any, Callable[[], None]]] = [
            ("Play / pause", "space", self.toggle_play),
            ("One tick back", "arrowleft", lambda: self.step(-1)),
            ("One tick forward", "arrowright", lambda: self.step(1)),
            ("One tick back (J)", "J", lambda: self.step(-1)),
            ("One tick forward (L)", "L", lambda: self.step(1)),
            ("Follow live", "F", self.follow_live),
            ("Top view", "T", lambda: self.camera("top")),
            ("View from behind the striker", "B", lambda: self.camera("behind")),
        ]
        for i, s in enumerate(SPEEDS):
            keys.append((f"Speed {s}x", str(i + 1), self._speed_setter(float(s))))
        self.commands = []
        for label, key, fn in keys:
            cmd = gui.add_command(label, hotkey=key)
            cmd.on_trigger(_ignore_event(fn))
            self.commands.append(cmd)

    def _speed_setter(self, speed: float) -> Callable[[], None]:
        return lambda: self.set_speed(speed)

    def update_matches(self, matches: list[dict[str, Any]]) -> None:
        """The match list of the viewer's last poll, into this browser's drop-down."""
        ids = {match_label(m): m["id"] for m in matches[:50]}
        with self.lock:
            if ids == self._match_ids:
                return
            chosen = self._match_ids.get(self.match_dd.value)
            self._match_ids = ids
            self.match_dd.options = tuple(ids) or (NONE,)
            keep = [k for k, v in ids.items() if v == chosen] or [
                k for k, v in ids.items() if v == self.status.match_id
            ]
            if keep:
                self.match_dd.value = keep[0]  # type: ignore[misc]  # viser's setter, mypy misreads it

    def _chosen(self) -> str | None:
        return self._match_ids.get(self.match_dd.value)

    def _match_chosen(self) -> None:
        mid = self._chosen()
        if mid is None:
            return
        try:
            trials = self.viewer.archive.trials(mid)
        except ArchiveError as e:
            self._set_detail(str(e))
            return
        self.trial_dd.options = tuple(
            f"trial {t['index'] + 1}: {t.get('outcome', '?')}" for t in trials
        ) or (NONE,)

    def _watch_chosen(self) -> None:
        mid = self._chosen()
        if mid is None:
            return
        info = next((m for m in self.viewer.match_list() if m.get("id") == mid), None)
        if info is not None and info.get("status") == "ended":
            self.load_replay(mid, 0, pinned=True)
        else:
            self.follow(mid, pinned=True)

    def _load_chosen(self) -> None:
        mid, choice = self._chosen(), self.trial_dd.value
        if mid and choice != NONE:
            self.load_replay(mid, int(choice.split(":")[0].split()[-1]) - 1, pinned=True)

    def _slider_moved(self) -> None:
        if self._syncing:
            return
        self.playing = False
        self.seek(float(self.slider.value))

    def _time_typed(self) -> None:
        if self._syncing:
            return
        self.playing = False
        self.seek(float(self.time_in.value))

    def _step_clicked(self, which: str) -> None:
        if which.startswith("◀"):
            self.step(-1)
        elif which.endswith("▶"):
            self.step(1)
        else:
            self.toggle_play()

    def _parts_changed(self) -> None:
        with self.lock:
            self.scene.set_overlay_parts({k for k, cb in self.part_cbs.items() if cb.value})

    def camera(self, view: str) -> None:
        place_camera(self.client.camera, self.geometry, view)

    # --- time ---------------------------------------------------------------------

    def set_speed(self, speed: float) -> None:
        with self.lock:
            self.speed = speed
            text = next((s for s in SPEEDS if float(s) == speed), None)
            if text is not None and self.speed_dd.value != text:
                self.speed_dd.value = text  # type: ignore[misc]  # as above
        self.draw_status(force=True)

    def toggle_play(self) -> None:
        with self.lock:
            self.playing = not self.playing
            if self.playing and self.mode == "live" and self.timeline.frames:
                self._show(len(self.timeline.frames) - 1)
            elif (
                self.playing and self.mode == "replay" and self.replay_t >= self.timeline.duration_s
            ):
                self._show(0)  # at the end, Play starts the trial again
        self.draw_status(force=True)

    def step(self, ticks: int) -> None:
        """Pause and move ``ticks`` control ticks (one frame each) back or forward."""
        with self.lock:
            if not self.timeline.frames:
                return
            self.playing = False
            self._show(max(0, min(len(self.timeline.frames) - 1, self.index + ticks)))
        self.draw_status(force=True)

    def seek(self, t: float) -> None:
        """Show the frame at time ``t`` (s) of the trial on screen."""
        with self.lock:
            if not self.timeline.frames:
                return
            self._show(self.timeline.index_at(t), t)
        self.draw_status(force=True)

    def advance(self, dt: float) -> None:
        """The playback thread's tick: a playing replay moves on by ``dt`` times the speed."""
        with self.lock:
            if self.mode != "replay" or not self.playing or not self.timeline.frames:
                return
            if self.replay_t >= self.timeline.duration_s:
                self.playing = False
            else:
                t = self.replay_t + dt * self.speed
                self._show(self.timeline.index_at(t), t)
        self.draw_status()

    def _show(self, index: int, t: float | None = None, live: bool = False) -> None:
        """Put frame ``index`` on screen: scene, trails, plots, overlays, time controls."""
        tl = self.timeline
        self.index = index
        f = tl.frames[index]
        self.replay_t = f.t if t is None else max(0.0, min(t, tl.duration_s))
        self.scene.show(f)
        self.frames_shown += 1
        now = time.monotonic() if live else None
        self._draw_trails(force=not live)
        self.plots.draw(tl.frames, tl.actions, tl.estimates, index, now)
        if self.mode == "replay":
            self._redraw_overlay()
        if now is None or now - self._slider_drawn >= STATUS_EVERY_S:
            self._slider_drawn = now or 0.0
            self._syncing = True
            self.slider.max = max(tl.duration_s, 0.02)
            self.slider.value = round(f.t, 2)  # type: ignore[misc]  # as above
            self.time_in.value = round(f.t, 2)  # type: ignore[misc]
            self._syncing = False

    def _draw_trails(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._trails_drawn < TRAILS_EVERY_S:
            return
        self._trails_drawn = now
        with self.lock:
            frames = self.timeline.frames[: self.index + 1] if self.trails_cb.value else None
            self.scene.show_trails(frames)

    # --- live ---------------------------------------------------------------------

    def follow_live(self) -> None:
        """Unpin and follow the newest live match (the exhibition first)."""
        target = self.viewer.live_target()
        with self.lock:
            self.pinned = False
        if target is None:
            self._set_detail("no live match right now: following the next one that starts")
            with self.lock:
                self._stop_spectator()
                self.mode = "idle"
            return
        self.follow(target)

    def follow(self, match_id: str, pinned: bool | None = None) -> None:
        """Watch ``match_id`` live (stops a replay or another live match)."""
        with self.lock:
            self._stop_spectator()
            if pinned is not None:
                self.pinned = pinned
            self.mode = "live"
            self.playing = True
            self.notes.clear()
            self.timeline = Timeline()
            self.index = 0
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
        return self.mode == "live" and self.status.connection in ("ended", "failed")

    def _on_message(self, m: dict[str, Any], source: Subscription) -> None:
        kind = m.get("type")
        nxt: str | None = None
        ask_why = False
        with self.lock:
            if self.mode != "live" or source is not self.sub:
                return  # a subscription that was replaced meanwhile
            if kind == "annotation":  # the server's, or the feed's merged ones (web.live_reader)
                if self.notes.update(m.get("role"), m.get("data")):
                    self._redraw_overlay()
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
        if nxt and not self.pinned:
            # Off this (the viewer loop's) thread: following subscribes anew.
            threading.Thread(target=self.follow, args=(nxt,), daemon=True).start()

    def _read_end_reason(self, source: Subscription) -> None:
        try:
            info = self.viewer.archive.match(source.match_id)
        except ArchiveError as e:
            self._set_detail(str(e))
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
        trial = int(m.get("trial", self.status.trial))
        if trial != self.status.trial or (
            self.timeline.frames and f.t < self.timeline.frames[-1].t
        ):
            self._new_trial(trial)
        self.status.time_left_s = m.get("time_left_s")
        dropped = self.timeline.add(f, actions_from_state_message(m))
        self.index = max(0, self.index - dropped)
        if self.playing:
            self._show(len(self.timeline.frames) - 1, live=True)
        else:  # paused: the plots still grow, the scene stays where the person put it
            tl = self.timeline
            self.plots.draw(tl.frames, tl.actions, tl.estimates, self.index, time.monotonic())

    def _new_trial(self, trial: int) -> None:
        self.status.trial = trial
        self.timeline = Timeline()
        self.index = 0
        self.playing = True
        self.notes.new_trial()  # keeps what the agent sent once (targets)
        self.plots.clear()
        self.scene.show_trails(None)
        self._redraw_overlay()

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

    def _redraw_overlay(self) -> None:
        with self.lock:
            if not self.overlay_cb.value:
                self.scene.show_overlay(None)
                return
            notes = self.timeline.notes
            if self.mode == "replay" and notes is not None and self.timeline.frames:
                tick = self.timeline.frames[self.index].tick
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
            self._set_detail(str(e))
            return
        if not tf.frames:
            self._set_detail(f"{match_id} trial {index + 1} has no frames")
            return
        info = next((m for m in self.viewer.match_list() if m.get("id") == match_id), {})
        with self.lock:
            self._stop_spectator()
            self.pinned = pinned
            self.mode = "replay"
            self.timeline = Timeline.of_trace(tf)
            self.playing = False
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

    def _set_detail(self, text: str) -> None:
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
            if self.status_md.content != text:
                self.status_md.content = text

    def close(self) -> None:
        with self.lock:
            self._stop_spectator()
            self.mode = "idle"


def _ignore_event(fn: Callable[[], None]) -> Callable[[Any], None]:
    return lambda _: fn()
