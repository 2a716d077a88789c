"""The status line: in place on a terminal, a line per change in a log."""

from __future__ import annotations

import io

from teleop.status import Status, StatusLine, render


def test_render_every_field() -> None:
    s = Status(
        connection="connected",
        role="striker",
        pad="Xbox 360 Controller",
        trial=2,
        trials=5,
        time_left_s=41.27,
        last_outcome="goal",
        last_mark=True,
        rtt_ms=3.6,
    )
    assert render(s) == (
        "connected | striker | pad: Xbox 360 Controller | trial 2/5 | 41.3 s left"
        " | last: goal (marked successful) | rtt 4 ms"
    )
    assert render(Status()) == "connecting | ? | trial - | rtt -"
    assert "Y/X to mark" in render(Status(last_outcome="saved"))
    assert "marked not successful" in render(Status(last_outcome="saved", last_mark=False))
    assert "0.0 s left" in render(Status(time_left_s=-0.01))


def test_log_gets_a_line_per_change_not_per_tick() -> None:
    out = io.StringIO()
    line = StatusLine(out, tty=False)
    line.update(connection="connected", role="keeper")
    for i in range(50):
        line.update(time_left_s=60 - i * 0.02, rtt_ms=float(i))
    line.update(trial=1)
    line.say("pad disconnected: sending neutral inputs")
    lines = out.getvalue().splitlines()
    assert len(lines) == 3
    assert lines[0].startswith("connected | keeper")
    assert "trial 1" in lines[1] and "rtt 49 ms" in lines[1]
    assert lines[2] == "pad disconnected: sending neutral inputs"


def test_terminal_redraws_in_place_at_most_ten_times_a_second() -> None:
    out = io.StringIO()
    now = [0.0]
    line = StatusLine(out, tty=True, clock=lambda: now[0])
    line.update(connection="connected", role="striker")
    for _ in range(50):  # one second at 50 Hz
        now[0] += 0.02
        line.update(time_left_s=60 - now[0])
    text = out.getvalue()
    assert "\n" not in text
    assert 9 <= text.count("\r\x1b[K") <= 12
    line.update(trial=3)  # a steady field redraws at once
    assert out.getvalue().endswith("trial 3 | 59.0 s left | rtt -")
    line.say("reconnected")
    assert "\r\x1b[Kreconnected\n\r\x1b[Kconnected" in out.getvalue()
    line.close()
    assert out.getvalue().endswith("\n")
