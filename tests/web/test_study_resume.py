"""The study page follows the served protocol, and a participant who reloads the page or
loses the connection goes on where they were: nothing lost, nothing played twice.

Real parts: a match server on loopback with a small protocol file, the page in Debian's
headless Chromium, the records in SQLite. Trials are short (1.5 s, nobody moves: each
ends as a timeout), so the test's time is the protocol's.
"""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from playwright.sync_api import Page

from tests.web.live import CuttingProxy, LiveServer, start_server

pytestmark = [pytest.mark.browser]

PROTOCOL = """
[study]
name = "resume-test"
title = "Resume test"
consent = "You agree to a test."
instructions = "Trials end by themselves."
intermission_s = 0.3

[[condition]]
name = "s-hag"
role = "striker"
opponent = "hag"
time_limit_s = 1.5

[[condition.block]]
name = "warm-up"
practice = true
trials = 1
break_s = 30

[[condition.block]]
name = "main"
trials = 2
"""


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[LiveServer, Path]]:
    d = tmp_path_factory.mktemp("study")
    (d / "resume.toml").write_text(PROTOCOL)
    db = d / "arena.sqlite3"
    s = start_server(db, study_file=d / "resume.toml")
    yield s, db
    s.stop()


def session_of(base: str, participant: str) -> dict[str, Any]:
    sessions = httpx.get(f"{base}/api/study/sessions", timeout=10).json()
    (mine,) = [s for s in sessions if s["participant"] == participant]
    out: dict[str, Any] = mine
    return out


def wait_session(base: str, participant: str, pred: Any, timeout_s: float = 40.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while True:
        s = session_of(base, participant)
        if pred(s):
            return s
        assert time.monotonic() < deadline, f"session not there in {timeout_s} s: {s['position']}"
        time.sleep(0.1)


def begin(page: Page, base: str, participant: str) -> None:
    page.goto(base + "/study.html")
    page.fill("input[name=participant]", participant)
    page.click("#setup-form button[type=submit]")
    page.wait_for_selector("#consent:visible")
    assert "You agree to a test." in page.inner_text("#consent-text")
    page.click("#consent-agree")
    page.wait_for_selector("#instructions:visible")
    assert "practice" in page.inner_text("#instr-title").lower()
    page.click("#begin")


def main_block_instructions(page: Page) -> None:
    """After the practice block: its break (skipped), then the main block's instructions."""
    page.wait_for_selector("#break:visible", timeout=20000)
    assert "The next block starts in" in page.inner_text("#break")
    page.click("#break-skip")
    page.wait_for_function(
        "() => !document.querySelector('#instructions').hidden"
        " && document.querySelector('#instr-title').innerText.startsWith('Block 2 of 2')",
        timeout=20000,
    )


def block_trials(db: Path, participant: str) -> list[tuple[str, int, int, int]]:
    """(block, block trial, practice, seat held) of the participant's stored trials, in order."""
    conn = sqlite3.connect(db)
    try:
        rows = conn.execute(
            "SELECT m.study_block_name, m.study_first_trial + t.idx, m.study_practice,"
            " t.seat_held FROM trials t JOIN matches m ON m.id = t.match_id"
            " WHERE m.participant = ? ORDER BY t.recorded_at",
            (participant,),
        ).fetchall()
    finally:
        conn.close()
    return [(b, int(k), int(p), int(h)) for b, k, p, h in rows]


DATA = [("warm-up", 0), ("main", 0), ("main", 1)]


def data_and_replayed(db: Path, participant: str) -> tuple[list[tuple[str, int]], list[int]]:
    """The trials that count, and the block trials played again: a trial whose seat was
    empty for a moment (the page reloading, a cut connection) does not count, and the
    block plays it again in a new match."""
    rows = block_trials(db, participant)
    data = [(b, k) for b, k, _, held in rows if held]
    return data, [k for _, k, _, held in rows if not held]


def in_trial(page: Page, index: int) -> None:
    page.wait_for_function(
        "(i) => window.arena && window.arena.game && window.arena.game.inTrial"
        " && window.arena.game.trial === i",
        arg=index,
        timeout=20000,
    )


def test_a_reload_mid_block_resumes_the_block(study: tuple[LiveServer, Path], page: Page) -> None:
    live, db = study
    begin(page, live.http, "P11")
    # The practice trial, then the instructions of the main block.
    main_block_instructions(page)
    page.click("#begin")
    in_trial(page, 1)  # the block's second trial in play
    before = page.evaluate("() => window.arena.game.matchId")
    page.reload()
    # Straight back into the block (no form, no consent): the same match's seat if the trial
    # is still on, else (a slow reload, past the 1.5 s trial) the block's next match.
    page.wait_for_function(
        "() => window.arena && window.arena.game && window.arena.game.conn.state === 'connected'",
        timeout=15000,
    )
    assert page.evaluate("() => document.body.dataset.step") == "game"
    if page.evaluate("() => window.arena.game.matchId") != before:
        assert live.get(f"/api/matches/{before}")["trial"] >= 1  # it had played its trial
    page.wait_for_selector("#results:visible", timeout=30000)
    assert page.inner_text("#results-title") == "Thank you!"
    data, replayed = data_and_replayed(db, "P11")
    assert data == DATA and replayed == [1]  # none lost, none twice
    counted = page.locator("#results-table tbody tr td:nth-child(5)").all_inner_texts()
    assert counted == ["practice", "yes", "no (seat left)", "yes"]
    # The practice trial is stored but is no demonstration, nor is the trial not held.
    demos = live.get("/api/demonstrations?participant=P11")
    assert len(demos) == 2
    assert session_of(live.http, "P11")["state"] == "done"


def test_a_dropped_connection_resumes_the_block(study: tuple[LiveServer, Path], page: Page) -> None:
    live, db = study
    proxy = CuttingProxy(live.port)
    try:
        begin(page, proxy.http, "P12")
        main_block_instructions(page)
        page.click("#begin")
        in_trial(page, 1)
        first = page.evaluate("() => window.arena.game.matchId")
        proxy.cut()
        page.wait_for_function(
            "() => window.arena.game.conn.state === 'reconnecting'", timeout=10000
        )
        # The seat resumes in the same match (within its grace), and the trial the cut fell
        # in is played again in the next one.
        page.wait_for_function("() => window.arena.game.conn.state === 'connected'", timeout=15000)
        page.wait_for_function(
            "(m) => window.arena && window.arena.game && window.arena.game.matchId !== m",
            arg=first,
            timeout=20000,
        )
        page.wait_for_selector("#results:visible", timeout=30000)
    finally:
        proxy.close()
    data, replayed = data_and_replayed(db, "P12")
    assert data == DATA and replayed == [1]
