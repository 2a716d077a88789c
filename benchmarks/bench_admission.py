"""What one websocket message costs the server's event loop in ``server.admission.parse``.

    .venv/bin/python benchmarks/bench_admission.py [--repeats 7] [--seconds 0.2]

``parse`` runs on the loop that ticks the matches, once for every message a
client sends: what it costs a hostile frame is how late a tick due meanwhile
is. Each frame below is parsed over and over for ``--seconds``, ``--repeats``
times; printed: its size, the answer, and microseconds per frame (the median
of the repeats and the lowest), for ``parse`` and for its nesting check alone
(``too_deep``), with the load average (a figure measured beside other work
is that work's too).

- the abuse benchmark's nested flood (benchmarks/bench_server_abuse.py
  ``nested``): ``{"a":`` 10 000 deep, 60 KB;
- arrays nested 30 000 deep, and an annotation nested 5 000 deep (issue 23);
- the scan's worst case: a bracket in a string, then 60 KB of brackets that nest
  31 deep and past the bound only at the end, within the annotation's item
  bound: the whole text is read and its quotes counted;
- a BIS-sized annotation (60 keys), a 16 KB one, an input and a ping: what
  every player pays.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arena_core.protocol import ErrorMsg
from server import admission


def frames() -> dict[str, str]:
    annotation = {"type": "annotation", "tick": 120, "data": {}}
    head = json.dumps(annotation)[:-2]  # '{..., "data": ' then the nested value, then '}'
    deep_annotation = head + '{"a":' * 5000 + "1" + "}" * 5000 + "}"
    # the scan's worst case: a bracket in a string (so quotes are counted), 30 deep
    # chains (31 with the three around them) within the item bound, past the bound at the end
    chain = "[" * 28 + "]" * 28
    worst = '{"type":"annotation","tick":1,"data":{"s":"[","a":[' + ",".join([chain] * 990)
    worst = worst[: 60_000 - 90] + "]," + "[" * 40 + "]" * 40 + "]}}"
    bis = {
        "type": "annotation",
        "tick": 3000,
        "data": {f"key_{i}": [i * 0.25, {"region": i % 7, "w": 0.5}] for i in range(60)},
    }
    big = {
        "type": "annotation",
        "tick": 3000,
        "data": {"trace": [[round(i * 0.01, 3), i % 3, "x" * 8] for i in range(330)]},
    }
    return {
        "nested objects 10 000 deep": '{"a":' * 10_000 + "1" + "}" * 10_000,
        "nested arrays 30 000 deep": "[" * 30_000 + "]" * 30_000,
        "annotation nested 5 000 deep": deep_annotation,
        "worst case: deep at the end": worst,
        "annotation, BIS-sized": json.dumps(bis),
        "annotation, 16 KB": json.dumps(big),
        "input": json.dumps(
            {
                "type": "input",
                "seq": 120,
                "tick": 118,
                "action": {"dx": 0.5, "dy": -0.25, "dtheta": 0.125, "kick": False},
            }
        ),
        "ping": json.dumps({"type": "ping", "id": 42}),
    }


def per_call_us(f: Callable[[str], object], data: str, seconds: float, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        n = 0
        t0 = time.perf_counter()
        end = t0 + seconds
        while True:
            for _ in range(20):
                f(data)
            n += 20
            now = time.perf_counter()
            if now >= end:
                break
        out.append((now - t0) / n * 1e6)
    return out


def answer(msg: object) -> str:
    return f"error {msg.code.value}" if isinstance(msg, ErrorMsg) else type(msg).__name__


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--seconds", type=float, default=0.2)
    args = ap.parse_args()
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, {os.cpu_count()} cores")
    print(
        f"{'frame':32s} {'bytes':>6s}  {'answer':22s} "
        f"{'parse us (median, min)':>24s}  {'too_deep us (median, min)':>26s}"
    )
    for name, data in frames().items():
        size = len(data.encode())
        got = answer(admission.parse(data))
        p = per_call_us(admission.parse, data, args.seconds, args.repeats)
        d = per_call_us(admission.too_deep, data, args.seconds, args.repeats)
        pm, dm = statistics.median(p), statistics.median(d)
        print(f"{name:32s} {size:6d}  {got:22s} {pm:14.1f} {min(p):9.1f}  {dm:16.1f} {min(d):9.1f}")
    load = os.getloadavg()
    print(f"load average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
