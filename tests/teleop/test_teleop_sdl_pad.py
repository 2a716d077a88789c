"""``SdlPad`` through SDL's game-controller layer, on SDL's virtual controller."""

from __future__ import annotations

from collections.abc import Iterator

import pygame
import pytest

from arena_core.types import NEUTRAL, Action, Role
from teleop.config import DEFAULT_KEYBOARD
from teleop.mapping import PadMapper
from teleop.pad import AXES, BUTTONS, SdlPad, open_pad

from .virtual_pad import VirtualController


@pytest.fixture
def virtual() -> Iterator[VirtualController]:
    v = VirtualController()
    v.attach()
    pygame.event.clear()
    yield v
    v.detach()
    pygame.event.clear()


@pytest.mark.parametrize("axis", AXES)
def test_every_axis_reads_in_sdl_convention(virtual: VirtualController, axis: str) -> None:
    pad = SdlPad(0)
    try:
        full = 1.0 if axis.endswith("trigger") else -1.0
        virtual.axis(axis, full)
        s = pad.poll()
        assert s.connected
        assert s.axis(axis) == pytest.approx(full, abs=1e-4)
        assert all(s.axis(a) == pytest.approx(0.0, abs=1e-4) for a in AXES if a != axis)
    finally:
        pad.close()


@pytest.mark.parametrize("button", BUTTONS)
def test_every_button(virtual: VirtualController, button: str) -> None:
    pad = SdlPad(0)
    try:
        assert pad.poll().buttons == frozenset()
        virtual.button(button, True)
        assert pad.poll().buttons == {button}
        virtual.button(button, False)
        assert pad.poll().buttons == frozenset()
    finally:
        pad.close()


def test_the_stick_through_the_mapping(virtual: VirtualController) -> None:
    pad = open_pad(None, DEFAULT_KEYBOARD)  # a pad is attached: no keyboard window
    try:
        assert isinstance(pad, SdlPad) and pad.name == "Virtual Controller"
        mapper = PadMapper(Role.STRIKER)
        virtual.axis("lefty", -1.0)  # up
        virtual.axis("rightx", -0.62)  # left, past the dead zone
        a = mapper.map(pad.poll()).action
        assert a.dx == pytest.approx(1.0, abs=1e-4)
        assert a.dtheta == pytest.approx(0.5, abs=1e-3)  # (0.62 - 0.24) / 0.76
        virtual.axis("lefty", 0.1)  # drift inside the dead zone
        virtual.axis("rightx", 0.0)
        assert mapper.map(pad.poll()).action == NEUTRAL
    finally:
        pad.close()


def test_a_tap_between_two_polls_is_not_lost(virtual: VirtualController) -> None:
    pad = SdlPad(0)
    try:
        pad.poll()
        virtual.button("a", True)
        # SDL reads the device between our polls (the virtual driver only reports
        # the state it holds at each read, so the read is made here by hand).
        pygame.event.pump()
        virtual.button("a", False)
        assert "a" in pad.poll().buttons  # pressed and released since the last poll
        assert pad.poll().buttons == frozenset()
    finally:
        pad.close()


def test_unplugging_gives_neutral_at_the_next_poll_and_replugging_resumes(
    virtual: VirtualController,
) -> None:
    pad = SdlPad(0)
    mapper = PadMapper(Role.STRIKER)
    try:
        virtual.axis("lefty", -1.0)
        virtual.button("a", True)
        assert mapper.map(pad.poll()).action == Action(dx=1.0, kick=True)  # -32768 clamps to -1
        virtual.detach()
        cmd = mapper.map(pad.poll())  # the very next poll
        assert not cmd.connected and cmd.action == NEUTRAL
        assert not mapper.map(pad.poll()).connected
        virtual.attach()
        virtual.axis("leftx", 1.0)
        cmd = mapper.map(pad.poll())
        assert cmd.connected
        assert cmd.action == Action(dy=-1.0)
    finally:
        pad.close()
