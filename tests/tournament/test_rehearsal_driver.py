"""The rehearsal's page driver reads the frames as the page draws them: latest wins.

A driver that fell behind gets the frames that queued meanwhile one after another; it acts on
the newest only (tournament/rehearsal_page.py), and an event (a trial's start, its outcome)
is read at once, in order, dropping a state frame from before it. No browser: the frames are
fed as Playwright hands them to ``PageDriver.on_frame``.
"""

from __future__ import annotations

import asyncio
import json
from typing import Any

from tournament.rehearsal_page import PageDriver, Participant, stick


def welcome() -> str:
    seats = {"striker": {"kind": "agent"}, "keeper": {"kind": "human"}}
    return json.dumps({"type": "welcome", "match": {"id": "m_1", "seats": seats}})


def state(tick: int, keeper_y: float = 0.0) -> str:
    pose = {"x": 4.36, "y": keeper_y, "theta": 3.14159}
    s = {
        "striker": {"x": 2.7, "y": 0.0, "theta": 0.0},
        "keeper": pose,
        "ball": {"x": 3.2, "y": 0.0},
        "ball_velocity": {"x": 0.0, "y": 0.0},
        "kicked": False,
        "keeper_dive": 0,
    }
    return json.dumps({"type": "state", "trial": 0, "tick": tick, "t": tick * 0.02, "state": s})


def event(kind: str) -> str:
    return json.dumps({"type": "event", "kind": kind, "trial": 0, "tick": 0, "detail": {}})


class Seen:
    """Stands for the model: keeps the ticks it was given."""

    def __init__(self) -> None:
        self.ticks: list[int] = []

    def act(self, obs: Any) -> Any:
        from arena_core.types import NEUTRAL

        self.ticks.append(obs.tick)
        return NEUTRAL

    def start_trial(self, index: int) -> None:
        pass

    def end_trial(self, outcome: Any) -> None:
        pass


def test_a_backlog_of_state_frames_is_read_newest_first_and_once() -> None:
    async def run() -> tuple[PageDriver, Seen]:
        d = PageDriver(page=None, who=Participant("K02", 1))
        d.on_frame(welcome())
        assert d.role == "keeper" and d.brain is not None
        seen = Seen()
        d.brain = seen  # type: ignore[assignment]
        d.on_frame(event("trial_start"))
        for tick in range(5):  # five frames that came together
            d.on_frame(state(tick))
        await asyncio.sleep(0)
        d.on_frame(state(5))  # then one on its own
        await asyncio.sleep(0)
        d.on_frame(state(6))
        d.on_frame(event("outcome"))  # the outcome after a frame not read yet: it is dropped
        await asyncio.sleep(0)
        return d, seen

    d, seen = asyncio.run(run())
    assert seen.ticks == [4, 5]
    assert (d.frames, d.frames_read, d.trials_started) == (7, 2, 1)
    assert len(d.frame_late_s) == 2 and d.lag()["frame_late_ms_p50"] is not None


def test_the_stick_is_the_inverse_of_the_pages_dead_zone() -> None:
    psi = 0.24
    for v in (0.25, 0.5, -0.75, 1.0):
        page = (abs(stick(v, psi)) - psi) / (1 - psi)  # input.js's deadZone
        assert abs(min(1.0, page) - abs(v)) < 2e-4
    assert stick(0.05, psi) == 0.0  # a thumb at rest
