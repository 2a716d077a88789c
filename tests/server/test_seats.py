"""The per-seat input rules of both clocks, driven directly (no sockets)."""

from __future__ import annotations

from arena_core.protocol import ActionMsg, ClientAnnotation, Input, SeatKind
from arena_core.types import NEUTRAL, Action, Role
from server.seats import Seat

LIMITS = (8, 0.02)  # 8 inputs a tick, 20 ms control period
HOLD = 0.25


class _Connected:
    """Stands in for a connection: the seat only checks that it has one."""


def _seat(role: Role = Role.STRIKER) -> Seat:
    s = Seat(role, SeatKind.HUMAN, None, token="t")
    s.client = _Connected()  # type: ignore[assignment]
    return s


def _inp(seq: int, tick: int = 0, **action: object) -> Input:
    return Input(type="input", seq=seq, tick=tick, action=ActionMsg(**action))  # type: ignore[arg-type]


def test_realtime_holds_then_goes_neutral() -> None:
    s = _seat()
    assert (
        s.take_input(_inp(1, dx=0.5), now=10.0, trial_tick=0, lockstep=False, limits=LIMITS) is None
    )
    # 0.24 s later the input still holds; 0.26 s later it has expired (hold_s = 0.25)
    assert s.action_for_tick(12, 10.24, False, HOLD) == Action(0.5)
    assert s.action_for_tick(13, 10.26, False, HOLD) == NEUTRAL
    assert s.ack_seq == 1


def test_newest_input_wins_but_a_press_is_kept() -> None:
    s = _seat()
    s.take_input(_inp(1, dx=1.0, kick=True), 0.0, 0, False, LIMITS)
    s.take_input(_inp(2, dx=-0.3), 0.001, 0, False, LIMITS)
    assert s.action_for_tick(1, 0.01, False, HOLD) == Action(-0.3, kick=True)
    assert s.action_for_tick(2, 0.03, False, HOLD) == Action(-0.3)  # the tap lasted one tick
    assert s.ack_seq == 2


def test_lockstep_takes_this_ticks_input_or_holds_and_counts_a_miss() -> None:
    s = _seat()
    s.take_input(_inp(1, tick=0, dx=0.7), 0.0, 0, True, LIMITS)
    assert s.answered(0)
    assert s.action_for_tick(0, 0.0, True, HOLD) == Action(0.7)
    assert not s.answered(1)
    assert s.action_for_tick(1, 1.0, True, HOLD) == Action(0.7)  # deadline passed: held
    assert (s.misses, s.total_misses) == (1, 1)
    assert s.take_input(_inp(2, tick=0, dx=0.1), 1.0, 2, True, LIMITS) is None  # late: ignored
    assert s.last_seq == 2 and not s.answered(2)
    err = s.take_input(_inp(3, tick=5), 1.0, 2, True, LIMITS)
    assert err is not None and err.code.value == "bad_tick"


def test_disconnected_seat_is_neutral_at_once() -> None:
    s = _seat()
    s.take_input(_inp(1, dx=1.0), 0.0, 0, False, LIMITS)
    s.drop()
    assert s.action_for_tick(1, 0.01, False, HOLD) == NEUTRAL


def test_checks_in_order() -> None:
    k = _seat(Role.KEEPER)
    assert k.take_input(_inp(1, kick=True), 0, 0, False, LIMITS).code.value == "wrong_role"  # type: ignore[union-attr]
    st = _seat()
    assert st.take_input(_inp(1, dive=-1), 0, 0, False, LIMITS).code.value == "wrong_role"  # type: ignore[union-attr]
    assert st.take_input(_inp(4), 0, 0, False, LIMITS) is None
    assert st.take_input(_inp(4), 0, 0, False, LIMITS).code.value == "bad_seq"  # type: ignore[union-attr]
    codes = [st.take_input(_inp(10 + i), 0.001, 0, False, LIMITS) for i in range(8)]
    # 1 input already in this 20 ms window, so 7 more pass and the 8th is refused
    assert [c is None for c in codes] == [True] * 7 + [False]
    assert codes[-1].code.value == "rate_limited"  # type: ignore[union-attr]
    # a new window (20 ms later) accepts inputs again
    assert st.take_input(_inp(30), 0.03, 0, False, LIMITS) is None


def test_annotations_are_kept_for_the_trace() -> None:
    s = _seat()
    note = ClientAnnotation(type="annotation", tick=3, data={"region": 2})
    assert s.take_annotation(note, 0.0, 3, LIMITS) is None
    assert s.notes == [(3, {"region": 2})]
    assert s.take_annotation(note, 0.0, None, LIMITS) is None  # between trials: dropped
    assert s.notes == [(3, {"region": 2})]
    future = ClientAnnotation(type="annotation", tick=9, data={})
    assert s.take_annotation(future, 0.0, 3, LIMITS).code.value == "bad_tick"  # type: ignore[union-attr]


def test_seat_tokens_are_safe_to_pass_as_command_line_arguments() -> None:
    import argparse

    from server.matches import new_token

    parser = argparse.ArgumentParser(exit_on_error=False)
    parser.add_argument("--token")
    for _ in range(2000):  # a urlsafe token began with "-" one time in 64
        token = new_token()
        assert len(token) == 32 and not token.startswith("-")
        assert parser.parse_args(["--token", token]).token == token
