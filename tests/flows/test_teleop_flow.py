"""README examples 25 to 28, as written, against `arena serve` as a process, with SDL's
virtual game controller as the pad (the same game-controller layer a real pad goes through).

``arena teleop`` runs in this process (SDL's virtual pad lives in the process
that made it): its command line is the README's, its Ctrl-C is a real SIGINT.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from arena_cli.main import main
from tests.flows.conftest import Served, ServeFactory
from tests.flows.readme import readme_argv

pytestmark = pytest.mark.slow

Drive = Callable[[], None]


@pytest.fixture(scope="module")
def pads() -> Iterator[list[Any]]:
    """Two virtual Xbox pads, index 0 and 1, for the whole module: SDL numbers devices by
    their place in its list, and pads unplugged and plugged again between tests moved."""
    saved = {k: os.environ.get(k) for k in ("SDL_VIDEODRIVER", "SDL_AUDIODRIVER")}
    os.environ.update(SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    import pygame

    from tests.teleop.virtual_pad import VirtualController

    made = [VirtualController(), VirtualController()]
    assert [v.attach() for v in made] == [0, 1]
    pygame.event.clear()
    yield made
    for v in reversed(made):  # the last first: SDL renumbers the ones after a detached pad
        v.detach()
    pygame.event.clear()
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def teleop(argv: list[str], drive: Drive) -> int:
    """``arena teleop`` in this thread while ``drive`` plays the pad in another, then Ctrl-C."""
    failures: list[BaseException] = []

    def driver() -> None:
        try:
            drive()
        except BaseException as e:
            failures.append(e)
        finally:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C, as the player stops it

    assert argv[:3] == [argv[0], "-m", "arena_cli.main"]
    t = threading.Thread(target=driver, daemon=True)
    t.start()
    status = main(argv[3:])
    t.join(10)
    if failures:
        raise failures[0]
    return status


def wait_seat(served: Served, role: str, timeout_s: float = 30) -> dict[str, Any]:
    def joined() -> dict[str, Any] | None:
        for m in served.get("/api/matches"):
            seat = m["seats"][role]
            if seat["kind"] == "human" and seat["connected"] and m["status"] != "ended":
                return dict(m)
        return None

    found: dict[str, Any] = served.wait_for(joined, timeout_s, what=f"the {role} seat joined")
    return found


def forward_and_kick(served: Served, pad: Any, match_id: str) -> None:
    """Stick forward and A tapped until the first trial is recorded."""
    pad.axis("lefty", -1.0)  # SDL: stick up is negative; the mapping's dx = "-lefty"
    try:
        deadline = time.monotonic() + 90
        while not served.get(f"/api/matches/{match_id}/trials"):
            assert time.monotonic() < deadline, "no trial recorded"
            pad.button("a", True)
            time.sleep(0.1)
            pad.button("a", False)
            time.sleep(0.15)
    finally:
        pad.axis("lefty", 0.0)


def dx_column(served: Served, match_id: str) -> list[float]:
    trace = served.get(f"/api/matches/{match_id}/trials/0/trace")["trace"]
    i = trace["columns"].index("striker_action_dx")
    return [r[i] for r in trace["rows"]]


def test_example_25_a_new_match_as_striker_against_hag(
    arena_serve: ServeFactory, pads: list[Any], capsys: pytest.CaptureFixture[str]
) -> None:
    served = arena_serve()
    argv = readme_argv(25, subs={"http://127.0.0.1:8000": served.url})
    seen: dict[str, Any] = {}

    def drive() -> None:
        m = wait_seat(served, "striker")
        seen["match"] = m
        forward_and_kick(served, pads[0], m["id"])

    assert teleop(argv, drive) == 0
    m = seen["match"]
    assert m["seats"]["keeper"]["kind"] == "agent" and m["seats"]["keeper"]["agent"] == "hag"
    assert m["trials"] == 5
    assert 1.0 in dx_column(served, m["id"]), "the stick never reached the server"
    assert "left the match" in capsys.readouterr().err


def test_example_26_the_open_keeper_seat_of_an_existing_match(
    arena_serve: ServeFactory, pads: list[Any], capsys: pytest.CaptureFixture[str]
) -> None:
    served = arena_serve()
    created = served.create(
        trials=2, striker={"kind": "agent", "agent": "feint"}, keeper={"kind": "human"}
    )
    argv = readme_argv(26, subs={"http://127.0.0.1:8000": served.url, "m_abc123": created["id"]})

    joined: list[str] = []

    def drive() -> None:
        joined.append(wait_seat(served, "keeper")["id"])  # the client claimed the open seat
        served.wait_trials(created["id"], 1)  # feint shoots within a few seconds

    assert teleop(argv, drive) == 0
    assert joined == [created["id"]]
    (trial, *_) = served.get(f"/api/matches/{created['id']}/trials")
    assert trial["outcome"] in ("goal", "saved", "missed")
    assert "left the match" in capsys.readouterr().err


def test_example_27_a_seat_by_token_with_the_second_pad(
    arena_serve: ServeFactory, pads: list[Any]
) -> None:
    served = arena_serve()
    created = served.create(
        trials=2, striker={"kind": "human"}, keeper={"kind": "agent", "agent": "hag"}
    )
    token = created["seats"]["striker"]["token"]
    ws = served.ws
    argv = readme_argv(
        27,
        subs={
            "ws://127.0.0.1:8000": ws,
            "m_abc123": created["id"],
            "--token T": f"--token {token}",
        },
    )
    assert argv[argv.index("--pad") + 1] == "1"

    def drive() -> None:
        wait_seat(served, "striker")
        forward_and_kick(served, pads[1], created["id"])  # pad 1 moves; pad 0 stays idle

    assert teleop(argv, drive) == 0
    assert 1.0 in dx_column(served, created["id"]), "the second pad did not drive the striker"


def test_example_28_a_mapping_printed_edited_and_used(
    arena_serve: ServeFactory,
    pads: list[Any],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    served = arena_serve()
    monkeypatch.chdir(tmp_path)
    printing, using = readme_argv(28, 0), readme_argv(28, 1)
    assert printing[-2:] == [">", "pad.toml"]  # the shell's redirection
    assert main(printing[3:-2]) == 0
    (tmp_path / "pad.toml").write_text(capsys.readouterr().out)
    # the edit: walk with the right stick's vertical axis instead of the left
    text = (tmp_path / "pad.toml").read_text()
    assert 'dx = "-lefty"' in text
    (tmp_path / "pad.toml").write_text(text.replace('dx = "-lefty"', 'dx = "-righty"'))
    argv = [*using, "--url", served.url, "--trials", "1"]
    seen: dict[str, Any] = {}

    def drive() -> None:
        m = wait_seat(served, "striker")
        seen["id"] = m["id"]
        pad = pads[0]
        # The old forward axis, held over the trial's first second (it begins after a 2 s
        # pause): with the edited mapping it must do nothing.
        pad.axis("lefty", -1.0)
        served.wait_trial_time(m["id"], 1.0)
        pad.axis("lefty", 0.0)
        forward = pad.axis
        pad.axis = lambda name, v: forward("righty" if name == "lefty" else name, v)
        forward_and_kick(served, pad, m["id"])  # now with the right stick

    assert teleop(argv, drive) == 0
    trace = served.get(f"/api/matches/{seen['id']}/trials/0/trace")["trace"]
    t, dx = trace["columns"].index("t"), trace["columns"].index("striker_action_dx")
    assert all(r[dx] == 0.0 for r in trace["rows"] if r[t] < 1.0), "the left stick still walks"
    assert 1.0 in [r[dx] for r in trace["rows"]], "the right stick does not walk"
