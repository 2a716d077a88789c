"""README examples 62-65 ("Running on a lab network"), run as the README writes them.

Example 62 starts `arena serve --lan` as a process (on a free port and a scratch
database, the only substitutions); example 63 is the operator's login in a real
headless Chromium at the address the server printed; 52 and 53 are the README's
curl commands with the printed token.
"""

from __future__ import annotations

import json
import re
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import sync_playwright

from tests.chromium import CHROMIUM, CHROMIUM_ARGS
from tests.flows.readme import readme_argv, readme_emphasis, readme_text
from tests.loopback import REPO


@dataclass
class Lan:
    url: str  # http://127.0.0.1:PORT
    operator_url: str  # as printed: http://ADDRESS:PORT/operator.html
    token: str


@pytest.fixture(scope="module")
def lan(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lan]:
    d = tmp_path_factory.mktemp("lan")
    argv = readme_argv(62, subs={"--port 8000": "--port 0", "data/study.sqlite3": str(d / "s.db")})
    log = d / "serve.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            [*argv, "--no-exhibition"], cwd=REPO, stdout=out, stderr=subprocess.STDOUT
        )
    try:
        deadline = time.monotonic() + 60
        found = None
        while found is None:
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            found = re.search(
                r"on (http://127\.0\.0\.1:\d+)/.*operator login: (\S+)\s+admin token: (\S+)",
                log.read_text(),
                re.S,
            )
            time.sleep(0.05)
        while not _answers(found.group(1)):  # printed before uvicorn listens
            assert time.monotonic() < deadline and proc.poll() is None, log.read_text()
            time.sleep(0.05)
        yield Lan(found.group(1), found.group(2), found.group(3))
    finally:
        proc.terminate()
        proc.wait(20)
    assert "Traceback" not in log.read_text()


def _answers(url: str) -> bool:
    try:
        return httpx.get(f"{url}/api/health", timeout=2).status_code == 200
    except httpx.HTTPError:
        return False


def _subs(lan: Lan) -> dict[str, str]:
    return {"http://127.0.0.1:8000": lan.url, "Bearer T": f"Bearer {lan.token}"}


def _curl(argv: list[str]) -> str:
    r = subprocess.run(argv, capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_example_62_binds_the_lab_network_with_a_token(lan: Lan) -> None:
    assert lan.operator_url.endswith("/operator.html") and len(lan.token) >= 16
    assert httpx.post(f"{lan.url}/api/matches", json={}).status_code == 401
    port = lan.url.rsplit(":", 1)[1]
    assert f":{port}/" in lan.operator_url


def test_example_63_the_operator_logs_in_then_the_lobby_plays(lan: Lan) -> None:
    assert "operator.html" in readme_text(63)
    [button] = readme_emphasis(63)
    assert Path(CHROMIUM).exists()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_context(viewport={"width": 1280, "height": 800}).new_page()
            page.goto(lan.operator_url)  # the address printed for the participants' machines
            page.fill("#login input[name=token]", lan.token)
            page.get_by_role("button", name=button).click()
            page.wait_for_selector("#operator-state[data-operator=true]")
            page.goto(lan.operator_url.removesuffix("operator.html"))
            page.click("[data-quick=striker-hag]")
            page.wait_for_url("**/play.html?match=*&role=striker")
            page.wait_for_function("() => window.arena.game.conn.state === 'connected'")
            mid = page.url.split("match=")[1].split("&")[0]
        finally:
            browser.close()
    ended = httpx.post(
        f"{lan.url}/api/matches/{mid}/end", headers={"Authorization": f"Bearer {lan.token}"}
    )
    assert ended.status_code == 200


def test_examples_64_and_65_send_the_token(lan: Lan) -> None:
    created = json.loads(_curl(readme_argv(64, subs=_subs(lan))))
    assert created["clock"] == "lockstep" and created["seats"]["striker"]["token"]
    assert json.loads(_curl(readme_argv(65, subs=_subs(lan)))) == []  # nobody P07 yet, but admitted
    without = httpx.get(f"{lan.url}/api/demonstrations?participant=P07")
    assert without.status_code == 401
    httpx.post(
        f"{lan.url}/api/matches/{created['id']}/end",
        headers={"Authorization": f"Bearer {lan.token}"},
    )
