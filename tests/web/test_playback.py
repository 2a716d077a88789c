"""A viewer session's playback, without viser: which frame each step puts on screen."""

from __future__ import annotations

import math

import pytest

from arena_core.types import Pose, Vec2
from web.frames import NO_ACTIONS, ViewFrame
from web.playback import Playback
from web.timeline import MAX_LIVE_FRAMES, Timeline


def frame(tick: int) -> ViewFrame:
    return ViewFrame(tick, tick * 0.02, Pose(3.0, 0.0, 0.0), Pose(4.36, 0.0, math.pi), Vec2(3.2, 0))


def replay(n: int = 51) -> Playback:
    pb = Playback()
    tl = Timeline([frame(i) for i in range(n)], [NO_ACTIONS] * n, [None] * n)
    pb.start_replay(tl, pinned=True)
    return pb


def test_a_replay_starts_paused_and_plays_at_its_speed_to_the_end() -> None:
    pb = replay()  # 1.0 s of frames, 0.02 s apart
    assert (pb.mode, pb.pinned, pb.playing, pb.index) == ("replay", True, False, 0)
    assert pb.advance(0.1) is None  # paused: nothing moves
    assert pb.toggle() is None and pb.playing  # Play, from where it is
    pb.speed = 2.0
    shown = pb.advance(0.1)  # 0.1 s at speed 2: 0.2 s on, frame 10
    assert shown == (10, pytest.approx(0.2))
    pb.show(*shown)  # type: ignore[misc]
    assert pb.index == 10 and pb.replay_t == pytest.approx(0.2)
    pb.show(pb.timeline.index_at(5.0), 5.0)  # past the end: clamped to the trial
    assert pb.index == 50 and pb.replay_t == pytest.approx(1.0)
    assert pb.advance(0.1) is None and not pb.playing  # at the end it pauses
    assert pb.toggle() == (0, None)  # and Play there starts the trial again


def test_step_pauses_and_clamps_seek_finds_the_frame_at_a_time() -> None:
    pb = replay()
    pb.playing = True
    assert pb.step(-3) == (0, None) and not pb.playing
    assert pb.step(70) == (50, None)
    assert pb.seek(0.51) == (25, 0.51)  # the last frame at or before 0.51 s
    assert pb.seek(-1.0) == (0, -1.0)
    assert Playback().step(1) is None and Playback().seek(0.5) is None  # no frames


def test_live_follows_the_newest_frame_until_paused() -> None:
    pb = Playback()
    assert pb.mode == "idle" and pb.frame is None
    pb.start_live(pinned=False)
    assert (pb.mode, pb.playing, pb.pinned) == ("live", True, False)
    assert [pb.add_live(frame(i), NO_ACTIONS) for i in range(3)] == [0, 1, 2]
    pb.show(2)
    assert pb.toggle() is None and not pb.playing  # pause
    assert pb.add_live(frame(3), NO_ACTIONS) is None  # paused: the frame is kept, not shown
    assert pb.index == 2 and len(pb.timeline.frames) == 4
    assert pb.toggle() == (3, None)  # Play goes to the newest
    assert pb.advance(1.0) is None  # the playback thread moves replays only


def test_a_live_trial_starts_at_a_new_index_or_when_time_goes_back() -> None:
    pb = Playback()
    pb.start_live()
    pb.add_live(frame(5), NO_ACTIONS)
    assert not pb.is_new_trial(0, 0, frame(6))
    assert pb.is_new_trial(1, 0, frame(6))  # the message says another trial
    assert pb.is_new_trial(0, 0, frame(1))  # time went back: the next trial's first frames
    pb.playing = False
    pb.new_trial()
    assert pb.timeline.frames == [] and pb.index == 0 and pb.playing


def test_the_index_shown_follows_the_frames_when_the_oldest_go() -> None:
    pb = Playback()
    pb.start_live()
    for i in range(MAX_LIVE_FRAMES):
        pb.add_live(frame(i), NO_ACTIONS)
    pb.playing = False
    pb.show(1000)
    pb.add_live(frame(MAX_LIVE_FRAMES), NO_ACTIONS)  # past the limit: the oldest tenth goes
    dropped = MAX_LIVE_FRAMES // 10 + 1
    assert len(pb.timeline.frames) == MAX_LIVE_FRAMES + 1 - dropped
    assert pb.index == 1000 - dropped
    assert pb.frame is not None and pb.frame.tick == 1000  # still the same frame on screen
    pb.show(100)  # a frame of those that go next: the oldest kept is shown
    for i in range(dropped):
        pb.add_live(frame(MAX_LIVE_FRAMES + 1 + i), NO_ACTIONS)
    assert pb.index == 0
    pb.stop()
    assert pb.mode == "idle"
