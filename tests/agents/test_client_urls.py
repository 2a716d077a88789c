"""The one parser of match and server URLs (agents.match_url), as each client reads it."""

from __future__ import annotations

import pytest

from agents.client import ClientError
from agents.client import ws_url as agent_ws_url
from agents.match_url import MatchAddress, parse_match_url
from web.spectator import ws_url as spectator_ws_url


@pytest.mark.parametrize(
    ("url", "expected", "ws"),
    [
        (
            "ws://127.0.0.1:8000/ws/matches/m_1",
            MatchAddress("http://127.0.0.1:8000", "ws://127.0.0.1:8000", "m_1"),
            "ws://127.0.0.1:8000/ws/matches/m_1",
        ),
        (
            "https://arena.example/api/matches/m_2/",
            MatchAddress("https://arena.example", "wss://arena.example", "m_2"),
            "wss://arena.example/ws/matches/m_2",
        ),
        (
            " http://h:1/arena/api/matches/m%203 ",  # behind a proxy, an escaped id
            MatchAddress("http://h:1", "ws://h:1", "m 3", "/arena"),
            "ws://h:1/arena/ws/matches/m%203",
        ),
        (
            "http://h:1/study/matches/m_4",  # a page under a path
            MatchAddress("http://h:1", "ws://h:1", "m_4", "/study"),
            "ws://h:1/study/ws/matches/m_4",
        ),
    ],
)
def test_match_urls(url: str, expected: MatchAddress, ws: str) -> None:
    a = parse_match_url(url)
    assert a == expected and a.ws_url() == ws and agent_ws_url(url) == ws
    assert a.api_url("/api/health") == f"{expected.http_base}{expected.prefix}/api/health"


def test_a_server_base_url_names_no_match_and_may_have_a_path() -> None:
    assert parse_match_url("http://h:1/") == MatchAddress("http://h:1", "ws://h:1", None)
    assert spectator_ws_url("http://h:1", "m_1") == "ws://h:1/ws/matches/m_1"
    assert spectator_ws_url("https://h/arena/", "m_1") == "wss://h/arena/ws/matches/m_1"
    with pytest.raises(ValueError, match="names no match"):
        parse_match_url("http://h:1").ws_url()


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("ftp://x/ws/matches/m_1", "not a server URL"),
        ("h:1/ws/matches/m_1", "not a server URL"),
        ("http:///ws/matches/m_1", "not a server URL"),
        ("http://h:1/matches/", "no match id after /matches/"),
        ("http://h:1/lobby", "names no match"),
    ],
)
def test_bad_urls_say_why(url: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_match_url(url)


def test_the_agent_client_says_a_bad_url_as_its_error() -> None:
    with pytest.raises(ClientError, match="not a server URL"):
        agent_ws_url("localhost:8000/api/matches/m_1")
    with pytest.raises(ClientError, match="names no match"):
        agent_ws_url("http://localhost:8000")
