"""One ``arena serve`` process for the fuzz tests of this folder (its start costs ~5 s)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.fuzz import serve_process
from tests.fuzz.serve_process import ServeProcess


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServeProcess]:
    """The server with its per-connection budgets widened (REST is the same as by default)."""
    tmp = tmp_path_factory.mktemp("fuzz")
    s = serve_process.start(tmp / "arena.sqlite3", tmp / "serve.log", serve_process.wide_args())
    yield s
    assert s.stop() == 0, s.log_text()[-3000:]
