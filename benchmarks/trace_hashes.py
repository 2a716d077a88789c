"""One sha256 per trace of a fixed matrix of plays, and one over all: the refactor's proof.

What is played (all of it deterministic, so the same code gives the same hashes):
  - in-process (``arena_core.rollout.iter_set``, the default trial config, annotations
    kept): every registered striker against every registered keeper, ``--seeds`` set
    seeds, ``--trials`` trials a set;
  - tournament sets (``tournament.sets.play_set``, the tournament's config: exact
    sensing for an agent that asks, a time limit, the d* series): a few pairings;
  - through a real ``arena serve`` on loopback (a process of its own, started from the
    working directory with this environment, so ``PYTHONPATH`` picks the code): lockstep
    matches with both seats played by the server, and a ``--via`` set (both seats
    ``remote_agent``, played from here over the websocket); every recorded trace is read
    back over REST.

Each trace is hashed as canonical JSON (sorted keys, ``repr`` floats) of its rows,
events, annotations and result. Run it at two commits and compare:

    cd /tmp/base && PYTHONPATH=/tmp/base .venv/bin/python /work/main/benchmarks/trace_hashes.py \
        --out /tmp/base.txt
    .venv/bin/python benchmarks/trace_hashes.py --compare /tmp/base.txt

``--compare`` exits 1 and names the traces that differ.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

from agents.registry import make_agent, names
from arena_core.rollout import iter_set
from arena_core.types import Role
from tournament.plan import SetTask
from tournament.sets import play_set
from tournament.via import play_set_via

SERVER_MATCHES = (  # (striker, keeper, seed): lockstep, both seats played by the server
    ("bis", "hag", 3),
    ("feint", "strategic", 4),
    ("corner", "keeper-hedge", 5),
    ("human-model:2", "keeper-eager", 6),
)
TOURNAMENT_SETS = (("bis", "strategic", 7), ("feint", "hag", 8), ("random", "keeper-late", 9))
VIA_SETS = (("bis", "strategic", 10), ("feint", "keeper-slow", 11))


def digest(obj: object) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def roles_of(role: Role) -> list[str]:
    return [n for n in names() if role in make_agent(n).roles]


def in_process(seeds: int, trials: int) -> dict[str, str]:
    out: dict[str, str] = {}
    for s in roles_of(Role.STRIKER):
        for k in roles_of(Role.KEEPER):
            for seed in range(seeds):
                striker, keeper = make_agent(s, Role.STRIKER), make_agent(k, Role.KEEPER)
                for p in iter_set(striker, keeper, trials, seed):
                    body = {"trace": p.trace.to_json(), "result": p.result.to_json()}
                    out[f"inproc {s} {k} seed {seed} trial {p.result.index}"] = digest(body)
    return out


def task(striker: str, keeper: str, seed: int, trials: int, pairing: int = 0) -> SetTask:
    return SetTask("hashes", pairing, striker, keeper, 0, seed, trials, 30.0, 0.1)


def record_body(rec: Any) -> dict[str, object]:
    return {"outcomes": rec.outcomes, "results": rec.results, "d_star": rec.d_star}


def tournament_sets(trials: int) -> dict[str, str]:
    out = {}
    for s, k, seed in TOURNAMENT_SETS:
        rec = play_set(task(s, k, seed, trials))
        out[f"set {s} {k} seed {seed}"] = digest(json.loads(json.dumps(record_body(rec))))
    return out


def start_server(db: Path, log: Path) -> tuple[subprocess.Popen[bytes], str]:
    with log.open("w") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", "arena_cli.main", "serve", "--port", "0", "--db", str(db),
             "--no-exhibition", "--log-level", "warning"],
            cwd=os.getcwd(), env=os.environ.copy(), stdout=f, stderr=subprocess.STDOUT,
        )  # fmt: skip
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        assert proc.poll() is None, log.read_text()
        found = re.search(r"(http://127\.0\.0\.1:\d+)/", log.read_text())
        if found:
            try:
                if httpx.get(f"{found.group(1)}/api/health", timeout=2).status_code == 200:
                    return proc, found.group(1)
            except httpx.HTTPError:
                pass
        time.sleep(0.1)
    proc.kill()
    raise SystemExit(f"arena serve did not start: {log.read_text()}")


def wait_ended(http: httpx.Client, match_id: str, timeout_s: float = 600) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        info: dict[str, Any] = http.get(f"/api/matches/{match_id}").json()
        if info["status"] == "ended":
            return info
        time.sleep(0.2)
    raise SystemExit(f"match {match_id} did not end")


def server_traces(
    http: httpx.Client, label: str, match_id: str, trials: int, timeout_s: float = 60
) -> dict[str, str]:
    # A match says "ended" before its last trial's row is committed: wait for the rows.
    deadline = time.monotonic() + timeout_s
    while len(rows := http.get(f"/api/matches/{match_id}/trials").json()) < trials:
        if time.monotonic() > deadline:
            raise SystemExit(f"match {match_id}: {len(rows)} of {trials} trials recorded")
        time.sleep(0.1)
    out = {}
    for row in rows:
        i = row["index"]
        got = http.get(f"/api/matches/{match_id}/trials/{i}/trace").json()
        body = {"trace": got["trace"], "result": got["result"]}
        out[f"{label} trial {i}"] = digest(body)
    return out


def through_server(trials: int) -> dict[str, str]:
    import asyncio

    out: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="trace-hashes-") as tmp:
        proc, url = start_server(Path(tmp) / "db.sqlite3", Path(tmp) / "serve.log")
        try:
            with httpx.Client(base_url=url, timeout=60) as http:
                for s, k, seed in SERVER_MATCHES:
                    body = {
                        "trials": trials,
                        "clock": "lockstep",
                        "seed": seed,
                        "time_limit_s": 30.0,
                        "intermission_s": 0.0,
                        "striker": {"kind": "agent", "agent": s},
                        "keeper": {"kind": "agent", "agent": k},
                        "label": f"hashes {s} {k}",
                    }
                    r = http.post("/api/matches", json=body)
                    assert r.status_code == 201, r.text
                    mid = r.json()["id"]
                    info = wait_ended(http, mid)
                    assert info["end_reason"] == "set complete", info["end_reason"]
                    out.update(server_traces(http, f"server {s} {k} seed {seed}", mid, trials))

                async def via(t: SetTask) -> Any:
                    async with httpx.AsyncClient(base_url=url, timeout=60) as ah:
                        return await play_set_via(ah, url, t)

                for pairing, (s, k, seed) in enumerate(VIA_SETS, 1):
                    rec = asyncio.run(via(task(s, k, seed, trials, pairing)))
                    key = f"via {s} {k} seed {seed}"
                    out[f"{key} record"] = digest(json.loads(json.dumps(record_body(rec))))
                    label = f"tournament hashes pairing {pairing} set 0"  # as via.py labels it
                    ids = [m["id"] for m in http.get("/api/matches").json() if m["label"] == label]
                    assert len(ids) == 1, f"{label!r}: {len(ids)} matches"
                    out.update(server_traces(http, key, ids[0], trials))
        finally:
            proc.terminate()
            proc.wait(30)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2, help="set seeds per in-process pairing")
    ap.add_argument("--trials", type=int, default=2, help="trials a set")
    ap.add_argument("--no-server", action="store_true", help="skip the arena serve part")
    ap.add_argument("--out", help="write the hashes to this file too")
    ap.add_argument("--compare", help="a file of hashes written by --out: exit 1 on a difference")
    args = ap.parse_args()
    import arena_core

    print(f"# code: {Path(arena_core.__file__).resolve().parents[1]}", file=sys.stderr)
    t0 = time.perf_counter()
    hashes = in_process(args.seeds, args.trials)
    hashes.update(tournament_sets(args.trials))
    if not args.no_server:
        hashes.update(through_server(args.trials))
    total = hashlib.sha256("".join(f"{k}={v}\n" for k, v in hashes.items()).encode()).hexdigest()
    lines = [f"{v}  {k}" for k, v in hashes.items()]
    lines.append(f"{total}  ALL ({len(hashes)} traces)")
    print("\n".join(lines))
    print(f"# {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n")
    if args.compare:
        theirs = dict(
            (line[66:], line[:64]) for line in Path(args.compare).read_text().splitlines()
        )
        mine = dict((line[66:], line[:64]) for line in lines)
        diff = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
        for k in diff:
            print(f"DIFFERS: {k}", file=sys.stderr)
        print(f"# {'equal' if not diff else f'{len(diff)} differ'}", file=sys.stderr)
        return 1 if diff else 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
