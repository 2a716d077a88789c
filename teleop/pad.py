"""The pad interface between SDL and the mapping, and its three implementations.

A pad is polled once per control tick and returns a ``PadState`` snapshot in
SDL's game-controller vocabulary (the Xbox layout): axes ``leftx``, ``lefty``,
``rightx``, ``righty`` in [-1, 1] with SDL's signs (+x right, +y DOWN: pushing a
stick up gives a negative value), triggers ``lefttrigger``/``righttrigger`` in
[0, 1], and button names ``a``, ``b``, ``x``, ``y``, ``leftshoulder``, ...
Everything past this module (the mapping, the client) sees only ``PadState``, so
the tests drive it with ``ScriptedPad`` and no device.

- ``SdlPad``: a real pad through ``pygame._sdl2.controller`` (SDL's game
  controller database maps every pad it knows to the Xbox layout).
- ``KeyboardPad``: the keyboard of a small pygame window, pretending to be a pad
  (keys push virtual sticks and buttons), for machines with no pad.
- ``ScriptedPad``: states from a script, for tests.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
# A pad driven from a terminal has no focused window; SDL would drop its events
# whenever a window of ours exists but is not focused.
os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
# Ctrl-C belongs to the client's event loop (a clean leave), not to SDL's handler.
os.environ.setdefault("SDL_NO_SIGNAL_HANDLERS", "1")

STICK_AXES = ("leftx", "lefty", "rightx", "righty")
TRIGGER_AXES = ("lefttrigger", "righttrigger")
AXES = STICK_AXES + TRIGGER_AXES
BUTTONS = (
    "a",
    "b",
    "x",
    "y",
    "back",
    "guide",
    "start",
    "leftstick",
    "rightstick",
    "leftshoulder",
    "rightshoulder",
    "dpup",
    "dpdown",
    "dpleft",
    "dpright",
)


class PadError(Exception):
    """No usable pad (or keyboard window): a one-line reason for the user."""


@dataclass(frozen=True, slots=True)
class PadState:
    """One poll of a pad. ``buttons`` holds the buttons held now *and* those
    pressed and released since the previous poll, so a tap shorter than a tick
    still counts. ``quit`` is set when the user closed the keyboard window."""

    connected: bool
    axes: Mapping[str, float] = field(default_factory=dict)
    buttons: frozenset[str] = frozenset()
    quit: bool = False

    def axis(self, name: str) -> float:
        return self.axes.get(name, 0.0)


DISCONNECTED = PadState(connected=False)


class Pad(Protocol):
    name: str

    def poll(self) -> PadState:
        """The state now; call once per control tick (it also drains SDL's events)."""
        ...

    def close(self) -> None: ...


def state(
    axes: Mapping[str, float] | None = None, buttons: Iterable[str] = (), connected: bool = True
) -> PadState:
    """A connected ``PadState``; checks names so a typo in a test script fails loudly."""
    axes = dict(axes or {})
    bad = [n for n in axes if n not in AXES] + [b for b in buttons if b not in BUTTONS]
    if bad:
        raise ValueError(f"unknown pad control(s): {', '.join(map(str, bad))}")
    return PadState(connected, axes, frozenset(buttons))


class ScriptedPad:
    """A pad whose n-th poll returns ``script(n)`` (or ``script[n]``, then the
    last state forever). Tests use it for every pad path, disconnects included."""

    def __init__(
        self, script: Sequence[PadState] | Callable[[int], PadState], name: str = "scripted pad"
    ) -> None:
        self.name = name
        self._script = script
        self.polls = 0
        self.closed = False

    def poll(self) -> PadState:
        n = self.polls
        self.polls += 1
        if callable(self._script):
            return self._script(n)
        if not self._script:
            return DISCONNECTED
        return self._script[min(n, len(self._script) - 1)]

    def close(self) -> None:
        self.closed = True


def _pygame() -> Any:
    import pygame

    return pygame


def _normalise(axis: str, raw: int) -> float:
    # SDL reports sticks in -32768..32767 and triggers in 0..32767.
    v = raw / 32767.0
    lo = 0.0 if axis in TRIGGER_AXES else -1.0
    return lo if v < lo else 1.0 if v > 1.0 else v


class SdlPad:
    """Game controller ``index`` (0 = the first pad SDL found) through SDL.

    When the pad is unplugged ``poll`` returns ``DISCONNECTED`` at once; when a
    game controller is plugged in again it is opened and used.
    """

    def __init__(self, index: int = 0) -> None:
        pg = _pygame()
        from pygame._sdl2 import controller

        self._pg, self._sdl = pg, controller
        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            # The event queue needs SDL's video subsystem, not a window.
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        pg.display.init()
        controller.init()
        count = controller.get_count()
        if index >= count:
            raise PadError(f"no game controller {index} (SDL sees {count} joystick(s))")
        if not controller.is_controller(index):
            raise PadError(f"joystick {index} is not a game controller SDL knows")
        self.index = index
        self._ctl: Any = None
        self._open(index)
        self._pressed: set[str] = set()
        self._button_ids = {getattr(pg, f"CONTROLLER_BUTTON_{_SDL_BUTTON[b]}"): b for b in BUTTONS}
        self._axis_ids = {a: getattr(pg, f"CONTROLLER_AXIS_{_SDL_AXIS[a]}") for a in AXES}

    def _open(self, index: int) -> None:
        self._ctl = self._sdl.Controller(index)
        self._instance = self._ctl.as_joystick().get_instance_id()
        self.name = str(self._ctl.name)

    def _handle(self, ev: Any) -> None:
        pg = self._pg
        if ev.type == pg.CONTROLLERDEVICEREMOVED and self._ctl is not None:
            if ev.instance_id == self._instance:
                self._ctl.quit()
                self._ctl = None
        elif ev.type == pg.CONTROLLERDEVICEADDED and self._ctl is None:
            self._open(ev.device_index)
        elif (
            ev.type == pg.CONTROLLERBUTTONDOWN
            and self._ctl is not None
            and ev.instance_id == self._instance
            and ev.button in self._button_ids
        ):
            self._pressed.add(self._button_ids[ev.button])

    def poll(self) -> PadState:
        for ev in self._pg.event.get():
            self._handle(ev)
        ctl = self._ctl
        if ctl is None or not ctl.attached():
            self._pressed.clear()
            return DISCONNECTED
        axes = {a: _normalise(a, ctl.get_axis(i)) for a, i in self._axis_ids.items()}
        held = {b for i, b in self._button_ids.items() if ctl.get_button(i)}
        buttons = frozenset(held | self._pressed)
        self._pressed.clear()
        return PadState(True, axes, buttons)

    def close(self) -> None:
        if self._ctl is not None:
            self._ctl.quit()
            self._ctl = None


_SDL_AXIS = {
    "leftx": "LEFTX",
    "lefty": "LEFTY",
    "rightx": "RIGHTX",
    "righty": "RIGHTY",
    "lefttrigger": "TRIGGERLEFT",
    "righttrigger": "TRIGGERRIGHT",
}
_SDL_BUTTON = {
    "a": "A",
    "b": "B",
    "x": "X",
    "y": "Y",
    "back": "BACK",
    "guide": "GUIDE",
    "start": "START",
    "leftstick": "LEFTSTICK",
    "rightstick": "RIGHTSTICK",
    "leftshoulder": "LEFTSHOULDER",
    "rightshoulder": "RIGHTSHOULDER",
    "dpup": "DPAD_UP",
    "dpdown": "DPAD_DOWN",
    "dpleft": "DPAD_LEFT",
    "dpright": "DPAD_RIGHT",
}


def parse_control(control: str) -> tuple[str, float] | str:
    """``"lefty-"`` -> ("lefty", -1.0), ``"a"`` -> "a"; ValueError for anything else.

    A keyboard key drives either one half of a virtual axis or one button.
    """
    if control[-1:] in "+-" and control[:-1] in AXES:
        return control[:-1], (1.0 if control[-1] == "+" else -1.0)
    if control in BUTTONS:
        return control
    raise ValueError(
        f"unknown pad control {control!r}: use a button ({', '.join(BUTTONS)}) "
        f"or an axis half such as 'lefty-' ({', '.join(AXES)} with + or -)"
    )


class KeyboardPad:
    """The keyboard of a small pygame window, read as a pad.

    ``keys`` maps pygame key names ("w", "up", "space") to pad controls (see
    ``parse_control``). Key state comes from KEYDOWN/KEYUP events, and is
    cleared when the window loses focus so a key released elsewhere never stays
    held. Closing the window or Escape sets ``quit``.
    """

    name = "keyboard"

    def __init__(self, keys: Mapping[str, str], window: bool = True) -> None:
        pg = _pygame()
        self._pg = pg
        try:
            pg.display.init()
            if window:
                pg.display.set_mode((360, 80))
                pg.display.set_caption("arena teleop: keyboard")
        except pg.error as e:
            raise PadError(f"no pad, and no window for the keyboard fallback: {e}") from None
        self._keys: dict[int, tuple[str, float] | str] = {}
        for key_name, control in keys.items():
            try:
                code = pg.key.key_code(key_name)
            except ValueError:
                raise PadError(f"unknown key name {key_name!r}") from None
            self._keys[code] = parse_control(control)
        self._held: set[int] = set()
        self._pressed: set[int] = set()
        self._quit = False

    def poll(self) -> PadState:
        pg = self._pg
        for ev in pg.event.get():
            if ev.type == pg.KEYDOWN:
                if ev.key == pg.K_ESCAPE:
                    self._quit = True
                self._held.add(ev.key)
                self._pressed.add(ev.key)
            elif ev.type == pg.KEYUP:
                self._held.discard(ev.key)
            elif ev.type == pg.QUIT:
                self._quit = True
            elif ev.type == pg.WINDOWFOCUSLOST:
                self._held.clear()
        axes: dict[str, float] = {}
        buttons: set[str] = set()
        for code in self._held | self._pressed:
            control = self._keys.get(code)
            if isinstance(control, tuple):
                if code in self._held:  # a tap moves nothing; it only presses buttons
                    axes[control[0]] = axes.get(control[0], 0.0) + control[1]
            elif control is not None:
                buttons.add(control)
        self._pressed.clear()
        axes = {a: max(-1.0, min(1.0, v)) for a, v in axes.items()}
        return PadState(True, axes, frozenset(buttons), quit=self._quit)

    def close(self) -> None:
        self._pg.display.quit()


def open_pad(index: int | None, keyboard_keys: Mapping[str, str]) -> Pad:
    """Pad ``index`` if given; else the first game controller, else the keyboard."""
    if index is not None:
        return SdlPad(index)
    from pygame._sdl2 import controller

    controller.init()
    if controller.get_count() > 0 and controller.is_controller(0):
        return SdlPad(0)
    return KeyboardPad(keyboard_keys)
