"""The section 4.1 mapping: every axis and button of the default table, the dead zone."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from arena_core.types import NEUTRAL, Action, Role
from teleop.config import DEFAULT_CONFIG, DEFAULT_DEAD_ZONE, TeleopConfig
from teleop.mapping import PadMapper, apply_dead_zone
from teleop.pad import AXES, BUTTONS, DISCONNECTED, ScriptedPad, state


def act(role: Role, axes: dict[str, float] | None = None, buttons: tuple[str, ...] = ()) -> Action:
    return PadMapper(role).map(state(axes, buttons)).action


def test_default_dead_zone_is_the_xbox_pads_noise_floor() -> None:
    # XInput's XINPUT_GAMEPAD_LEFT_THUMB_DEADZONE: 7849 / 32767 = 0.2395...
    assert DEFAULT_CONFIG.dead_zone == DEFAULT_DEAD_ZONE == 0.24


@pytest.mark.parametrize(
    ("axes", "expected"),
    [
        ({"lefty": -1.0}, Action(dx=1.0)),  # left stick up: forward
        ({"lefty": 1.0}, Action(dx=-1.0)),  # down: backward
        ({"leftx": -1.0}, Action(dy=1.0)),  # left: the robot's left (+y of its frame)
        ({"leftx": 1.0}, Action(dy=-1.0)),  # right: its right
        ({"rightx": -1.0}, Action(dtheta=1.0)),  # right stick left: counter-clockwise
        ({"rightx": 1.0}, Action(dtheta=-1.0)),  # right: clockwise
        ({"righty": -1.0}, NEUTRAL),  # unused axes do nothing
        ({"righty": 1.0}, NEUTRAL),
        ({"lefttrigger": 1.0}, NEUTRAL),
        ({"righttrigger": 1.0}, NEUTRAL),
    ],
)
@pytest.mark.parametrize("role", list(Role))
def test_axis_directions(role: Role, axes: dict[str, float], expected: Action) -> None:
    assert act(role, axes) == expected


def test_axes_combine() -> None:
    # Half-way up and full left, right stick 0.62 right:
    # dead zone 0.24 maps 0.62 to (0.62 - 0.24) / 0.76 = 0.5.
    a = act(Role.STRIKER, {"lefty": -0.62, "leftx": -1.0, "rightx": 0.62})
    assert a.dx == pytest.approx(0.5)
    assert a.dy == pytest.approx(1.0)
    assert a.dtheta == pytest.approx(-0.5)


@pytest.mark.parametrize(
    ("raw", "expected"),
    [
        (0.0, 0.0),
        (0.1, 0.0),
        (0.24, 0.0),  # at the threshold: still noise
        (-0.24, 0.0),
        (0.62, 0.5),  # (0.62 - 0.24) / (1 - 0.24) = 0.38 / 0.76
        (-0.43, -0.25),  # -(0.43 - 0.24) / 0.76 = -0.19 / 0.76
        (1.0, 1.0),
        (-1.0, -1.0),
        (1.3, 1.0),  # out of range input is clamped
        (math.nan, 0.0),
    ],
)
def test_dead_zone_hand_checked(raw: float, expected: float) -> None:
    assert apply_dead_zone(raw, 0.24) == pytest.approx(expected)


@given(
    st.floats(-1.0, 1.0),
    st.floats(-1.0, 1.0),
    st.floats(0.0, 0.95),
)
def test_dead_zone_invariants(a: float, b: float, dz: float) -> None:
    fa, fb = apply_dead_zone(a, dz), apply_dead_zone(b, dz)
    assert -1.0 <= fa <= 1.0
    assert apply_dead_zone(-a, dz) == -fa  # symmetric
    if abs(a) <= dz:
        assert fa == 0.0
    if a <= b:
        assert fa <= fb  # monotonic: pushing further never walks slower


def test_dead_zone_of_the_config_applies_to_every_axis() -> None:
    mapper = PadMapper(Role.STRIKER, TeleopConfig(dead_zone=0.5))
    a = mapper.map(state({"lefty": -0.45, "leftx": -0.45, "rightx": -0.45})).action
    assert a == NEUTRAL
    a = mapper.map(state({"lefty": -0.75, "leftx": 0.75, "rightx": -0.75})).action
    assert (a.dx, a.dy, a.dtheta) == pytest.approx((0.5, -0.5, 0.5))


def test_a_kicks_for_the_striker_only() -> None:
    assert act(Role.STRIKER, buttons=("a",)) == Action(kick=True)
    assert act(Role.KEEPER, buttons=("a",)) == NEUTRAL


@pytest.mark.parametrize(("leftx", "side"), [(-1.0, 1), (-0.5, 1), (1.0, -1), (0.3, -1)])
def test_a_with_the_sticks_side_dives_for_the_keeper(leftx: float, side: int) -> None:
    a = act(Role.KEEPER, {"leftx": leftx}, ("a",))
    assert a.dive == side  # stick left -> +1, the keeper's own left (Action.dive)
    assert a.dy * side > 0  # the same side it walks to
    assert not a.kick


def test_no_dive_without_a_side_or_for_the_striker() -> None:
    assert act(Role.KEEPER, {"leftx": 0.2}, ("a",)).dive == 0  # inside the dead zone
    assert act(Role.KEEPER, {"lefty": -1.0}, ("a",)).dive == 0  # forward is no side
    assert act(Role.STRIKER, {"leftx": -1.0}, ("a",)).dive == 0
    assert act(Role.KEEPER, {"leftx": -1.0}).dive == 0  # a side without the button


@pytest.mark.parametrize("button", [b for b in BUTTONS if b not in ("a", "x", "y")])
@pytest.mark.parametrize("role", list(Role))
def test_other_buttons_do_nothing(role: Role, button: str) -> None:
    cmd = PadMapper(role).map(state({"leftx": -1.0}, (button,)))
    assert cmd.action == Action(dy=1.0)
    assert cmd.mark is None


def test_marks_fire_once_per_press() -> None:
    polls = [
        state(),
        state(buttons=("y",)),
        state(buttons=("y",)),  # still held: no second mark
        state(),
        state(buttons=("y",)),
        state(buttons=("x",)),
        state(buttons=("x", "a")),
    ]
    mapper = PadMapper(Role.STRIKER)
    marks = [mapper.map(s).mark for s in polls]
    assert marks == [None, True, None, None, True, False, None]


def test_marks_do_not_move_the_robot() -> None:
    for button in ("x", "y"):
        assert PadMapper(Role.KEEPER).map(state(buttons=(button,))).action == NEUTRAL


def test_disconnected_pad_is_neutral() -> None:
    mapper = PadMapper(Role.STRIKER)
    assert mapper.map(state({"lefty": -1.0}, ("a",))).action.kick
    cmd = mapper.map(DISCONNECTED)
    assert cmd.action == NEUTRAL
    assert not cmd.connected
    # Holding Y through the unplugging counts as a new press when it comes back.
    assert mapper.map(state(buttons=("y",))).mark is True


def test_custom_table_swaps_sticks() -> None:
    from teleop.config import AxisBinding

    cfg = TeleopConfig(
        dx=AxisBinding("righty", -1.0),
        dy=AxisBinding("rightx", -1.0),
        dtheta=AxisBinding("leftx", -1.0),
        kick="rightshoulder",
        dive="leftshoulder",
    )
    s = PadMapper(Role.STRIKER, cfg)
    assert s.map(state({"righty": -1.0}, ("rightshoulder",))).action == Action(dx=1.0, kick=True)
    assert s.map(state({"leftx": 1.0}, ("a",))).action == Action(dtheta=-1.0)
    k = PadMapper(Role.KEEPER, cfg)
    assert k.map(state({"rightx": 1.0}, ("leftshoulder",))).action == Action(dy=-1.0, dive=-1)


def test_scripted_pad_plays_its_script_then_holds_the_last_state() -> None:
    pad = ScriptedPad([state({"lefty": -1.0}), state(buttons=("a",))])
    mapper = PadMapper(Role.STRIKER)
    actions = [mapper.map(pad.poll()).action for _ in range(4)]
    assert actions == [Action(dx=1.0), Action(kick=True), Action(kick=True), Action(kick=True)]
    assert ScriptedPad(lambda n: DISCONNECTED if n == 1 else state()).poll().connected


def test_state_rejects_unknown_controls() -> None:
    with pytest.raises(ValueError, match="unknown pad control"):
        state({"leftz": 1.0})
    with pytest.raises(ValueError, match="unknown pad control"):
        state(buttons=("z",))
    assert set(AXES) >= {"leftx", "lefty", "rightx", "righty"}


def test_the_concede_button_fires_once_a_press_and_must_be_a_button_of_its_own() -> None:
    from teleop.config import parse_config

    m = PadMapper(Role.KEEPER)
    assert m.map(state(buttons=("b",))).concede is True
    assert m.map(state(buttons=("b",))).concede is False  # held: once a press
    assert m.map(state()).concede is False
    assert m.map(state(buttons=("b",))).concede is True
    with pytest.raises(ValueError, match="concede must differ"):
        parse_config({"buttons": {"concede": "y"}})
