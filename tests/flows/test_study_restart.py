"""README example 18: a study block survives its server. ``arena serve`` killed (SIGKILL)
in the middle of a participant's block and started again on the same database goes on at
the block's next trial, with no trial lost or played twice, and the participant's page
finds it by itself.

Real parts: ``arena serve`` as a process (twice, on one port and one SQLite file), the study
page in Debian's headless Chromium. The time from the server answering again to the block's
next trial being under way is printed (issue 23's target: 5 s); it is a figure, not asserted.
"""

from __future__ import annotations

import socket
import sqlite3
import time
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Page

from tests.flows.conftest import ServeFactory
from tests.flows.readme import readme_text
from tests.web.study_protocols import protocol, write_protocol

pytestmark = [pytest.mark.slow, pytest.mark.browser]
TRIALS = 3


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def stored(db: Path) -> list[tuple[str, int, str, str]]:
    """(match, block trial, match status, end reason) of every stored trial, in order."""
    conn = sqlite3.connect(db)
    try:
        rows = conn.execute(
            "SELECT m.id, m.study_first_trial + t.idx, m.status, coalesce(m.end_reason, '')"
            " FROM trials t JOIN matches m ON m.id = t.match_id"
            " WHERE m.participant = 'P21' ORDER BY t.recorded_at"
        ).fetchall()
    finally:
        conn.close()
    return [(m, int(k), s, r) for m, k, s, r in rows]


def test_a_block_goes_on_at_its_next_trial_after_the_server_was_killed(
    arena_serve: ServeFactory, page: Page, tmp_path: Path
) -> None:
    said = readme_text(18)  # the README's restart, done as it says
    assert "kill -9" in said and "same `--db`" in said and "`interrupted`" in said
    study = write_protocol(tmp_path, protocol(("striker", "hag", TRIALS, 1.5), pause=0.3))
    db = tmp_path / "study.sqlite3"
    port = free_port()
    args = ("--port", str(port), "--study", str(study))
    first = arena_serve(*args, db=db)
    page.goto(first.url + "/study.html")
    page.fill("input[name=participant]", "P21")
    page.click("#setup-form button[type=submit]")
    page.click("#consent-agree")
    page.click("#begin")
    # Trial 2 of the block under way (trial 1 stored): kill the server in it.
    page.wait_for_function(
        "() => window.arena && window.arena.game && window.arena.game.inTrial"
        " && window.arena.game.trial === 1",
        timeout=30000,
    )
    old_match = page.evaluate("() => window.arena.game.matchId")
    first.proc.kill()
    first.proc.wait(10)
    first.stopped = True
    assert [k for _, k, _, _ in stored(db)] == [0]
    page.wait_for_function("() => window.arena.game.conn.state === 'reconnecting'", timeout=10000)

    second = arena_serve(*args, db=db)
    back = time.monotonic()
    # The page goes on by itself: a new match, from the block's second trial.
    page.wait_for_function(
        "(old) => window.arena && window.arena.game && window.arena.game.matchId !== old"
        " && window.arena.game.inTrial",
        arg=old_match,
        timeout=30000,
    )
    resumed = time.monotonic() - back
    print(f"\nthe block's next trial was under way {resumed:.2f} s after the server answered")
    page.wait_for_selector("#results:visible", timeout=60000)
    rows = stored(db)
    assert [k for _, k, _, _ in rows] == list(range(TRIALS))  # none lost, none twice
    matches = list(dict.fromkeys(m for m, _, _, _ in rows))
    assert matches[0] == old_match and len(matches) == 2
    (killed,) = {(s, r) for m, _, s, r in rows if m == old_match}
    assert killed == ("interrupted", "interrupted: the server stopped during trial 2")
    new = httpx.get(f"{second.url}/api/matches/{matches[1]}", timeout=10).json()
    assert new["status"] == "ended" and new["end_reason"] == "set complete"
    assert new["trials"] == TRIALS - 1
    cells = page.locator("#results-table tbody tr").all_inner_texts()
    assert [c.split("\t")[1] for c in cells] == ["1", "2", "3"]
