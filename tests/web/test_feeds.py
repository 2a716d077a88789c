"""What the viewer keeps of a live match, and its one spectator connection per match.

The bounds (``web.feeds.Notes``, ``web.timeline.Timeline``) are checked on their
own; the shared feed against a real match server on loopback: several
subscriptions to one match are one spectator of the server, a late one gets the
match as it stands, and the connection goes when the last one leaves.
"""

from __future__ import annotations

import math
import threading
from typing import Any

from arena_core.types import Pose, Vec2
from tests.waiting import wait_for
from tests.web.live import LiveServer
from web.feeds import MAX_NOTE_BYTES, MAX_NOTE_KEYS, TRIAL_KEYS, Notes, Subscription
from web.frames import NO_ACTIONS, ViewFrame
from web.timeline import MAX_LIVE_FRAMES, Timeline
from web.viewer import Viewer

# --- the bounds ---------------------------------------------------------------------------


def test_notes_keep_the_newest_keys_within_their_bounds() -> None:
    notes = Notes()
    notes.update("striker", {"targets": [1, 2, 3]})
    for i in range(10 * MAX_NOTE_KEYS):  # an agent that names a new key every time
        assert notes.update("striker", {f"k{i}": i, "region": i})
    kept = notes.get("striker")
    assert kept is not None and len(kept) == MAX_NOTE_KEYS
    assert kept["region"] == 10 * MAX_NOTE_KEYS - 1  # rewritten each time: never the oldest
    assert f"k{10 * MAX_NOTE_KEYS - 1}" in kept and "k0" not in kept
    assert "targets" not in kept  # the least recently written went first
    notes.update("keeper", {"big": "x" * (MAX_NOTE_BYTES // 2)})
    notes.update("keeper", {"bigger": "y" * (MAX_NOTE_BYTES // 2)})
    assert list(notes.get("keeper") or {}) == ["bigger"]  # the bytes, not only the keys
    assert notes.bytes <= 2 * MAX_NOTE_BYTES
    notes.update("keeper", {"huge": "z" * (MAX_NOTE_BYTES + 1)})  # alone above the bound
    assert "huge" not in (notes.get("keeper") or {})


def test_notes_refuse_other_roles_and_forget_the_trials_keys() -> None:
    notes = Notes()
    assert not notes.update("referee", {"x": 1}) and not notes.update("striker", [1, 2])
    assert notes.get("referee") is None and len(notes) == 0
    notes.update("striker", {"targets": [4], **{k: 1 for k in TRIAL_KEYS}})
    notes.new_trial()
    assert notes.get("striker") == {"targets": [4]}  # sent once a set, kept
    assert notes.bytes == len("targets") + len("[4]")


def frame(tick: int) -> ViewFrame:
    return ViewFrame(tick, tick * 0.02, Pose(3.0, 0.0, 0.0), Pose(4.36, 0.0, math.pi), Vec2(3.2, 0))


def test_a_live_timeline_keeps_its_last_frames() -> None:
    tl = Timeline()
    dropped = sum(tl.add(frame(k), NO_ACTIONS) for k in range(3 * MAX_LIVE_FRAMES))
    assert len(tl.frames) <= MAX_LIVE_FRAMES and len(tl.frames) + dropped == 3 * MAX_LIVE_FRAMES
    assert tl.frames[-1].tick == 3 * MAX_LIVE_FRAMES - 1
    assert len(tl.actions) == len(tl.estimates) == len(tl.frames)
    assert [f.tick for f in tl.frames] == list(range(tl.frames[0].tick, 3 * MAX_LIVE_FRAMES))


# --- one connection per match, on a real server --------------------------------------------


class Inbox:
    def __init__(self) -> None:
        self.messages: list[dict[str, Any]] = []
        self.lock = threading.Lock()

    def __call__(self, m: dict[str, Any], sub: Subscription) -> None:
        with self.lock:
            self.messages.append(m)

    def kinds(self) -> list[str]:
        with self.lock:
            return [str(m.get("type")) for m in self.messages]

    def count(self, kind: str) -> int:
        return self.kinds().count(kind)


def spectators(live: LiveServer, match_id: str) -> int:
    return int(live.get(f"/api/matches/{match_id}")["spectators"])


def test_browsers_on_one_match_share_one_spectator_connection(live: LiveServer) -> None:
    m = live.create(
        trials=3,
        time_limit_s=20.0,
        striker={"kind": "agent", "agent": "bis"},
        keeper={"kind": "agent", "agent": "hag"},
    )
    viewer = Viewer(live.http, port=0).start()
    try:
        first, second = Inbox(), Inbox()
        subs = [viewer.subscribe(m["id"], first), viewer.subscribe(m["id"], second)]
        wait_for(lambda: first.count("state") > 20 and second.count("state") > 20, what="frames")
        assert spectators(live, m["id"]) == 1 and viewer.feed_count() == 1
        # a late one: the match as it stands, from the feed (no new connection)
        late = Inbox()
        subs.append(viewer.subscribe(m["id"], late))
        wait_for(lambda: late.count("state") > 5, what="the late one's frames")
        kinds = late.kinds()
        assert kinds.index("welcome") < kinds.index("state")
        welcome = next(x for x in late.messages if x["type"] == "welcome")
        assert welcome["snapshot"]["state"] is not None  # the newest state, not the first one
        assert welcome["snapshot"]["tick"] > 20
        wait_for(lambda: late.count("annotation") > 0, what="BIS's annotations")
        assert spectators(live, m["id"]) == 1
        for s in subs[:2]:
            viewer.unsubscribe(s)
        states = late.count("state")
        wait_for(lambda: late.count("state") > states + 5, what="the last one still fed")
        assert spectators(live, m["id"]) == 1
        viewer.unsubscribe(subs[2])
        wait_for(lambda: spectators(live, m["id"]) == 0, what="the connection closed")
        assert viewer.feed_count() == 0
        # watching again starts a new connection
        again = Inbox()
        sub = viewer.subscribe(m["id"], again)
        wait_for(lambda: again.count("state") > 0, what="a new feed")
        assert spectators(live, m["id"]) == 1
        viewer.unsubscribe(sub)
    finally:
        viewer.close()
        live.end(m["id"])
