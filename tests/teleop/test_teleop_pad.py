"""The pads pygame gives us here: the keyboard window (dummy video driver) and SDL's
game-controller layer with no pad attached."""

from __future__ import annotations

from collections.abc import Iterator

import pygame
import pytest

from arena_core.types import Action, Role
from teleop.config import DEFAULT_KEYBOARD
from teleop.mapping import PadMapper
from teleop.pad import KeyboardPad, PadError, SdlPad, open_pad, parse_control


@pytest.fixture
def keyboard() -> Iterator[KeyboardPad]:
    pad = KeyboardPad(DEFAULT_KEYBOARD)
    pygame.event.clear()
    yield pad
    pad.close()


def press(*keys: int) -> None:
    for k in keys:
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=k, mod=0, unicode="", scancode=0))


def release(*keys: int) -> None:
    for k in keys:
        pygame.event.post(pygame.event.Event(pygame.KEYUP, key=k, mod=0, unicode="", scancode=0))


@pytest.mark.parametrize(
    ("key", "expected"),
    [
        (pygame.K_w, Action(dx=1.0)),
        (pygame.K_UP, Action(dx=1.0)),
        (pygame.K_s, Action(dx=-1.0)),
        (pygame.K_DOWN, Action(dx=-1.0)),
        (pygame.K_a, Action(dy=1.0)),
        (pygame.K_d, Action(dy=-1.0)),
        (pygame.K_q, Action(dtheta=1.0)),
        (pygame.K_LEFT, Action(dtheta=1.0)),
        (pygame.K_e, Action(dtheta=-1.0)),
        (pygame.K_RIGHT, Action(dtheta=-1.0)),
        (pygame.K_SPACE, Action(kick=True)),
        (pygame.K_y, Action()),
        (pygame.K_n, Action()),
        (pygame.K_z, Action()),  # not in the table
    ],
)
def test_every_default_key(keyboard: KeyboardPad, key: int, expected: Action) -> None:
    press(key)
    assert PadMapper(Role.STRIKER).map(keyboard.poll()).action == expected


def test_keys_are_held_until_released(keyboard: KeyboardPad) -> None:
    mapper = PadMapper(Role.KEEPER)
    press(pygame.K_w, pygame.K_a)
    assert mapper.map(keyboard.poll()).action == Action(dx=1.0, dy=1.0)
    assert mapper.map(keyboard.poll()).action == Action(dx=1.0, dy=1.0)  # no new events
    press(pygame.K_SPACE)
    assert mapper.map(keyboard.poll()).action == Action(dx=1.0, dy=1.0, dive=1)
    release(pygame.K_w, pygame.K_SPACE)
    assert mapper.map(keyboard.poll()).action == Action(dy=1.0)
    press(pygame.K_d)  # both sides held cancel out
    assert mapper.map(keyboard.poll()).action == Action()


def test_a_tap_within_one_tick_still_presses_a_button(keyboard: KeyboardPad) -> None:
    mapper = PadMapper(Role.STRIKER)
    press(pygame.K_y)
    release(pygame.K_y)
    press(pygame.K_w)
    release(pygame.K_w)  # a tapped movement key moves nothing
    cmd = mapper.map(keyboard.poll())
    assert cmd.mark is True
    assert cmd.action == Action()
    press(pygame.K_n)
    assert mapper.map(keyboard.poll()).mark is False


def test_focus_loss_releases_every_key(keyboard: KeyboardPad) -> None:
    press(pygame.K_w)
    assert keyboard.poll().axis("lefty") == -1.0
    pygame.event.post(pygame.event.Event(pygame.WINDOWFOCUSLOST))
    assert keyboard.poll().axes == {}


@pytest.mark.parametrize("ev", [pygame.QUIT, pygame.KEYDOWN])
def test_closing_the_window_or_escape_quits(keyboard: KeyboardPad, ev: int) -> None:
    assert not keyboard.poll().quit
    if ev == pygame.QUIT:
        pygame.event.post(pygame.event.Event(pygame.QUIT))
    else:
        press(pygame.K_ESCAPE)
    assert PadMapper(Role.STRIKER).map(keyboard.poll()).quit


def test_custom_keys_and_bad_key_names() -> None:
    pad = KeyboardPad({"i": "lefty-", "return": "a"})
    try:
        press(pygame.K_i, pygame.K_RETURN, pygame.K_w)
        assert PadMapper(Role.STRIKER).map(pad.poll()).action == Action(dx=1.0, kick=True)
    finally:
        pad.close()
    with pytest.raises(PadError, match="unknown key name 'nokey'"):
        KeyboardPad({"nokey": "a"})


def test_parse_control() -> None:
    assert parse_control("lefty-") == ("lefty", -1.0)
    assert parse_control("righttrigger+") == ("righttrigger", 1.0)
    assert parse_control("dpup") == "dpup"
    for bad in ("", "-", "lefty", "leftz+", "A"):
        with pytest.raises(ValueError, match="unknown pad control"):
            parse_control(bad)


def test_no_game_controller_here() -> None:
    # These machines have no pad: SDL's game-controller layer says so clearly, and
    # without --pad the client falls back to the keyboard.
    with pytest.raises(PadError, match="no game controller 0"):
        SdlPad(0)
    with pytest.raises(PadError, match="no game controller 3"):
        open_pad(3, DEFAULT_KEYBOARD)
    pad = open_pad(None, DEFAULT_KEYBOARD)
    try:
        assert isinstance(pad, KeyboardPad)
        assert pad.poll().connected
    finally:
        pad.close()
