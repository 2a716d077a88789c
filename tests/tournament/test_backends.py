"""``arena report`` and ``arena experiment learning`` on the backends of ``arena tournament``:
the same sets, records and outputs whichever plays them."""

from __future__ import annotations

import dataclasses
import json
import socket
from pathlib import Path

import pytest

from arena_cli.main import main
from tournament.backends import backend_session
from tournament.plan import BackendError
from tournament.ray_start import head_endpoint, probe_head
from tournament.store import Records


def arena(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    try:
        status = main(list(args))
    except SystemExit as e:
        status = int(e.code or 0)
    out, err = capsys.readouterr()
    return status, out, err


def learning(db: Path, backend: str) -> list[str]:
    return ["experiment", "learning", "--keepers", "hag", "--sets", "1", "--trials", "2",
            "--seed", "3", "--json", "-", "--db", str(db), "--workers", "2", "--no-progress",
            "--backend", backend]  # fmt: skip


def report(db: Path, out: Path, backend: str) -> list[str]:
    return ["report", "--quick", "--only", "feint-hag,corner-hag", "--out", str(out),
            "--db", str(db), "--workers", "2", "--no-progress", "--backend", backend]  # fmt: skip


def stored(db: Path) -> dict[str, list[object]]:
    """The sets of every tournament in ``db``, all but their wall-clock time."""
    with Records(db) as r:
        names = [n for (n,) in r.db.execute("SELECT name FROM tournament_runs ORDER BY name")]
        return {n: [dataclasses.replace(s, elapsed_s=0.0) for s in r.sets_of(n)] for n in names}


@pytest.mark.parametrize("command", ["report", "experiment"])
def test_address_needs_ray(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["report"] if command == "report" else ["experiment", "learning"]
    status, _, err = arena(capsys, *args, "--address", "10.0.0.1:6379")
    assert status == 2 and "--address needs --backend ray" in err


def test_an_unknown_backend_is_refused() -> None:
    with (
        pytest.raises(BackendError, match="unknown backend 'dask'"),
        backend_session("dask", None, 1),
    ):
        pass


@pytest.mark.slow
def test_local_and_ray_give_the_same_records_and_outputs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    try:
        import ray
    except ImportError:
        pytest.skip("Ray is not installed (pip install 'shaping-arena[ray]')")
    got: dict[str, tuple[str, str, dict[str, list[object]]]] = {}
    # local first: its process pool forks before Ray runs in this process
    for backend in ("local", "ray"):
        lab = tmp_path / backend
        status, out, err = arena(capsys, *learning(lab / "learning.sqlite3", backend))
        assert status == 0, err
        status, lines, err = arena(capsys, *report(lab / "report.sqlite3", lab / "rep", backend))
        assert status == 0, err
        got[backend] = (
            out,
            (lab / "rep" / "report.md").read_text(),
            stored(lab / "report.sqlite3"),
        )
        assert f"report: {lab / 'rep' / 'report.md'}" in lines
        assert not ray.is_initialized()  # the command's session shut its Ray down
    (local_json, local_md, local_sets), (ray_json, ray_md, ray_sets) = got["local"], got["ray"]
    assert json.loads(local_json) == json.loads(ray_json)
    assert json.loads(local_json)["cells"]  # a cell was played
    assert local_md == ray_md and "feint vs HAG" in local_md
    assert local_sets == ray_sets and len(local_sets) == 2
    png = "figure7_learning.png"
    assert (tmp_path / "local/rep" / png).read_bytes() == (tmp_path / "ray/rep" / png).read_bytes()


def closed_port() -> int:
    """A loopback port nobody listens on (bound, then closed)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize(
    ("address", "endpoint"),
    [
        ("10.0.0.1:6379", ("10.0.0.1", 6379)),
        ("ray://head.lab:10001", ("head.lab", 10001)),
        ("[::1]:6379", ("::1", 6379)),
        ("auto", None),
        ("local", None),
    ],
)
def test_head_endpoint(address: str, endpoint: tuple[str, int] | None) -> None:
    assert head_endpoint(address) == endpoint


@pytest.mark.parametrize("address", ["10.0.0.1", "head:", ":6379", "head:port", "head:70000"])
def test_a_malformed_address_is_one_line(address: str) -> None:
    with pytest.raises(BackendError, match="give the Ray head as HOST:PORT"):
        head_endpoint(address)


@pytest.mark.timeout(120)  # Ray's own retries took minutes
def test_an_unreachable_head_is_refused_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Was: ray.init retried 127.0.0.1:1 for minutes. Now the probe refuses it before Ray
    starts, through the command a lab types, and nothing is played or stored."""
    ray = pytest.importorskip("ray")
    address = f"127.0.0.1:{closed_port()}"
    db = tmp_path / "learning.sqlite3"
    status, out, err = arena(capsys, *learning(db, "ray"), "--address", address)
    assert status == 2 and out == ""
    assert f"cannot reach the Ray head at {address}" in err and "Traceback" not in err
    assert not ray.is_initialized()
    assert not db.exists() or stored(db) == {}


def test_a_listening_head_passes_the_probe() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        probe_head(f"127.0.0.1:{s.getsockname()[1]}", timeout_s=2.0)
