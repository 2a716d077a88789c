"""A pad for tests that SDL itself believes in: SDL's virtual joystick driver.

``SDL_JoystickAttachVirtual`` (SDL >= 2.0.14) adds a joystick of type game
controller, which SDL gives the Xbox mapping (buttons a, b, x, y, back, guide,
start, leftstick, rightstick, leftshoulder, rightshoulder, dpup, dpdown,
dpleft, dpright; axes leftx, lefty, rightx, righty, lefttrigger,
righttrigger, in that order). It is reached through ctypes in the SDL library
that pygame loaded, so ``teleop.pad.SdlPad`` reads it through the same
game-controller layer as a real pad, hot-plugging included.
"""

from __future__ import annotations

import ctypes
import glob
import os

import pygame

from teleop.pad import AXES, BUTTONS, TRIGGER_AXES

_JOYSTICK_TYPE_GAMECONTROLLER = 1


def _sdl() -> ctypes.CDLL:
    libs = os.path.join(os.path.dirname(pygame.__file__), os.pardir, "pygame.libs")
    found = glob.glob(os.path.join(libs, "libSDL2-2*.so*"))
    # The same file pygame's modules link to, so dlopen gives the loaded library.
    lib = ctypes.CDLL(found[0]) if found else ctypes.CDLL("libSDL2-2.0.so.0")
    lib.SDL_JoystickAttachVirtual.restype = ctypes.c_int
    lib.SDL_JoystickOpen.restype = ctypes.c_void_p
    lib.SDL_JoystickClose.argtypes = [ctypes.c_void_p]
    lib.SDL_JoystickSetVirtualAxis.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int16]
    lib.SDL_JoystickSetVirtualButton.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8]
    lib.SDL_JoystickDetachVirtual.argtypes = [ctypes.c_int]
    return lib


class VirtualController:
    """Plug in with ``attach``, move with ``axis``/``button``, unplug with ``detach``."""

    def __init__(self) -> None:
        from pygame._sdl2 import controller

        pygame.display.init()
        controller.init()
        self._lib = _sdl()
        self.index: int | None = None
        self._js: int | None = None

    def attach(self) -> int:
        index = self._lib.SDL_JoystickAttachVirtual(
            _JOYSTICK_TYPE_GAMECONTROLLER, len(AXES), len(BUTTONS), 0
        )
        if index < 0:
            raise RuntimeError("SDL refused a virtual joystick")
        self.index = index
        self._js = self._lib.SDL_JoystickOpen(index)
        for a in TRIGGER_AXES:  # a released trigger rests at the bottom of its range
            self.axis(a, 0.0)
        return index

    def axis(self, name: str, value: float) -> None:
        """``value`` in SDL's convention: -1..1 for sticks (+y down), 0..1 for triggers."""
        if name in TRIGGER_AXES:
            raw = round(-32768 + value * 65535)
        else:
            raw = round(value * 32767) if value >= 0 else round(value * 32768)
        self._lib.SDL_JoystickSetVirtualAxis(self._js, AXES.index(name), raw)

    def button(self, name: str, down: bool) -> None:
        self._lib.SDL_JoystickSetVirtualButton(self._js, BUTTONS.index(name), int(down))

    def detach(self) -> None:
        if self._js is not None:
            self._lib.SDL_JoystickClose(self._js)
            self._js = None
        if self.index is not None:
            self._lib.SDL_JoystickDetachVirtual(self.index)
            self.index = None
