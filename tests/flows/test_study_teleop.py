"""README example 17 as written: `arena teleop --study` plays a participant's session of the
served protocol with a pad, the same session the study page began, to its end.

``arena teleop`` runs in this process with SDL's virtual game controller as the pad (as in
tests/flows/test_teleop_flow.py); `arena serve` is a process serving a short protocol.
"""

from __future__ import annotations

import os
import sqlite3
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from arena_cli.main import main
from tests.flows.conftest import ServeFactory
from tests.flows.readme import readme_argv
from tests.web.study_protocols import protocol, write_protocol

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def pad() -> Iterator[Any]:
    saved = {k: os.environ.get(k) for k in ("SDL_VIDEODRIVER", "SDL_AUDIODRIVER")}
    os.environ.update(SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    import pygame

    from tests.teleop.virtual_pad import VirtualController

    v = VirtualController()
    assert v.attach() == 0
    pygame.event.clear()
    yield v
    v.detach()
    pygame.event.clear()
    for k, old in saved.items():
        if old is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = old


def test_example_17_teleop_plays_the_session_the_page_began(
    arena_serve: ServeFactory, pad: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study = write_protocol(tmp_path, protocol(("striker", "hag", 1, 1.5), practice=1, pause=0.3))
    served = arena_serve("--study", str(study))
    # The page began it: the code typed in and the consent given.
    s = httpx.post(f"{served.url}/api/study/sessions", json={"participant": "K01"}, timeout=10)
    sid = s.json()["id"]
    httpx.post(f"{served.url}/api/study/sessions/{sid}/consent", timeout=10).raise_for_status()
    argv = readme_argv(17, subs={"http://127.0.0.1:8000": served.url})
    assert argv[3:6] == ["teleop", "--study", "--participant"]
    done = threading.Event()

    def tap_a() -> None:  # the participant goes on past each text (and kicks at nothing)
        while not done.is_set():
            pad.button("a", True)
            time.sleep(0.1)
            pad.button("a", False)
            time.sleep(0.3)

    presser = threading.Thread(target=tap_a, daemon=True)
    presser.start()
    try:
        assert main(argv[3:]) == 0  # returns by itself when the session is done
    finally:
        done.set()
        presser.join(5)
    err = capsys.readouterr().err
    assert "You agree to a test." not in err  # consent was given on the page already
    assert "practice: you play the striker, 1 trial" in err and "session done" in err
    assert "block-0: 0 goals in 1 trial" in err or "block-0: 1 goal in 1 trial" in err
    view = httpx.get(f"{served.url}/api/study/sessions/{sid}", timeout=10).json()
    assert view["state"] == "done" and [b["played"] for b in view["blocks"]] == [1, 1]
    conn = sqlite3.connect(served.db)
    try:
        rows = conn.execute(
            "SELECT m.study_block_name, m.study_first_trial + t.idx FROM trials t"
            " JOIN matches m ON m.id = t.match_id WHERE m.participant = 'K01'"
            " ORDER BY t.recorded_at"
        ).fetchall()
    finally:
        conn.close()
    assert rows == [("practice-0", 0), ("block-0", 0)]
