"""The control panel of one viewer session: its widgets, its keys, and what each one does.

``Controls(session, gui)`` builds the panel in the browser's own ``client.gui`` (match
list, trial list, time slider and steps, speed, what to show, camera, the hotkeys) and
turns each widget's event into a call on its ``web.session.ViewerSession``
(``follow``, ``load_replay``, ``seek``, ``step``...). The session writes back the time
shown (``show_time``), the speed (``show_speed``) and the status text (``status_md``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import viser

from web.archive import ArchiveError, match_label
from web.scene import OVERLAY_PARTS

if TYPE_CHECKING:
    from web.session import ViewerSession

SPEEDS = ("0.25", "0.5", "1", "2", "4")
NONE = "(none)"


class Controls:
    def __init__(self, session: ViewerSession, gui: viser.GuiApi) -> None:
        self.session = session
        self._syncing = False  # the session moves the time widgets: not a person's seek
        self._match_ids: dict[str, str] = {}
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
        self.follow_btn.on_click(lambda _: self.session.follow_live())
        self.match_dd.on_update(lambda _: self._match_chosen())
        self.watch_btn.on_click(lambda _: self._watch_chosen())
        self.load_btn.on_click(lambda _: self._load_chosen())
        self.slider.on_update(lambda _: self._slider_moved())
        self.time_in.on_update(lambda _: self._time_typed())
        self.step_btns.on_click(lambda e: self._step_clicked(str(e.target.value)))
        self.speed_dd.on_update(lambda _: self.session.set_speed(float(self.speed_dd.value)))
        self.overlay_cb.on_update(lambda _: self.session.redraw_overlay())
        for cb in self.part_cbs.values():
            cb.on_update(lambda _: self._parts_changed())
        self.blocking_cb.on_update(
            lambda _: self.session.scene.set_blocking_visible(self.blocking_cb.value)
        )
        self.trails_cb.on_update(lambda _: self.session.draw_trails(force=True))
        self.camera_btns.on_click(
            lambda e: self.session.camera("top" if e.target.value == "Top" else "behind")
        )
        keys: list[tuple[str, Any, Callable[[], None]]] = [
            ("Play / pause", "space", self.session.toggle_play),
            ("One tick back", "arrowleft", lambda: self.session.step(-1)),
            ("One tick forward", "arrowright", lambda: self.session.step(1)),
            ("One tick back (J)", "J", lambda: self.session.step(-1)),
            ("One tick forward (L)", "L", lambda: self.session.step(1)),
            ("Follow live", "F", self.session.follow_live),
            ("Top view", "T", lambda: self.session.camera("top")),
            ("View from behind the striker", "B", lambda: self.session.camera("behind")),
        ]
        for i, s in enumerate(SPEEDS):
            keys.append((f"Speed {s}x", str(i + 1), self._speed_setter(float(s))))
        self.commands = []
        for label, key, fn in keys:
            cmd = gui.add_command(label, hotkey=key)
            cmd.on_trigger(_ignore_event(fn))
            self.commands.append(cmd)

    def _speed_setter(self, speed: float) -> Callable[[], None]:
        return lambda: self.session.set_speed(speed)

    def update_matches(self, matches: list[dict[str, Any]]) -> None:
        """The match list of the viewer's last poll, into this browser's drop-down."""
        ids = {match_label(m): m["id"] for m in matches[:50]}
        with self.session.lock:
            if ids == self._match_ids:
                return
            chosen = self._match_ids.get(self.match_dd.value)
            self._match_ids = ids
            self.match_dd.options = tuple(ids) or (NONE,)
            keep = [k for k, v in ids.items() if v == chosen] or [
                k for k, v in ids.items() if v == self.session.status.match_id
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
            trials = self.session.viewer.archive.trials(mid)
        except ArchiveError as e:
            self.session.set_detail(str(e))
            return
        self.trial_dd.options = tuple(
            f"trial {t['index'] + 1}: {t.get('outcome', '?')}" for t in trials
        ) or (NONE,)

    def _watch_chosen(self) -> None:
        mid = self._chosen()
        if mid is None:
            return
        info = next((m for m in self.session.viewer.match_list() if m.get("id") == mid), None)
        if info is not None and info.get("status") == "ended":
            self.session.load_replay(mid, 0, pinned=True)
        else:
            self.session.follow(mid, pinned=True)

    def _load_chosen(self) -> None:
        mid, choice = self._chosen(), self.trial_dd.value
        if mid and choice != NONE:
            self.session.load_replay(mid, int(choice.split(":")[0].split()[-1]) - 1, pinned=True)

    def _slider_moved(self) -> None:
        if self._syncing:
            return
        self.session.playback.playing = False
        self.session.seek(float(self.slider.value))

    def _time_typed(self) -> None:
        if self._syncing:
            return
        self.session.playback.playing = False
        self.session.seek(float(self.time_in.value))

    def _step_clicked(self, which: str) -> None:
        if which.startswith("◀"):
            self.session.step(-1)
        elif which.endswith("▶"):
            self.session.step(1)
        else:
            self.session.toggle_play()

    def _parts_changed(self) -> None:
        with self.session.lock:
            parts = {k for k, cb in self.part_cbs.items() if cb.value}
            self.session.scene.set_overlay_parts(parts)

    def show_time(self, duration_s: float, t: float) -> None:
        """The time widgets at ``t`` of a trial of ``duration_s`` (not read back as a seek)."""
        self._syncing = True
        try:
            self.slider.max = max(duration_s, 0.02)
            self.slider.value = round(t, 2)  # type: ignore[misc]  # viser's setter, as above
            self.time_in.value = round(t, 2)  # type: ignore[misc]
        finally:
            self._syncing = False

    def show_speed(self, speed: float) -> None:
        text = next((s for s in SPEEDS if float(s) == speed), None)
        if text is not None and self.speed_dd.value != text:
            self.speed_dd.value = text  # type: ignore[misc]  # as above


def _ignore_event(fn: Callable[[], None]) -> Callable[[Any], None]:
    return lambda _: fn()
