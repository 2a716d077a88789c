"""``arena learn``: shaping templates from demonstrations (section 3.2).

arena learn --out templates.json.gz                 # from the shipped demonstrations
arena learn --demos traces/ --out mine.json.gz      # a directory of trace JSON files
arena learn --demos records.sqlite --out mine.json  # trials stored by the server
arena learn --record-defaults                       # re-record and re-learn agents/data
"""

from __future__ import annotations

import argparse
import gzip
import json
import time
from pathlib import Path

from agents.bis import templates as tpl
from agents.bis.demonstrations import (
    DemonstrationError,
    demonstration_set_json,
    load_demonstrations,
)
from server.cli import UsageError


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0: {text!r}")
    return v


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("learn", help="learn BIS shaping templates from demonstrations")
    p.add_argument(
        "--demos",
        metavar="SOURCE",
        help="trace JSON file or directory, demonstration set, or SQLite database "
        "(default: the shipped demonstrations)",
    )
    p.add_argument("--out", metavar="PATH", help="template file to write (.json or .json.gz)")
    p.add_argument("--delta", type=_positive_float, default=tpl.reg.DELTA,
                   help=f"region distance threshold (default {tpl.reg.DELTA})")  # fmt: skip
    p.add_argument("--psi", type=_positive_float, default=tpl.tac.PSI,
                   help=f"activity threshold (default {tpl.tac.PSI})")  # fmt: skip
    p.add_argument("--c", type=_positive_float, default=tpl.tac.C_BOUND,
                   help=f"response bound constant, >= 1 (default {tpl.tac.C_BOUND})")  # fmt: skip
    p.add_argument(
        "--record-defaults",
        action="store_true",
        help="play the human-model subjects against HAG, keep the goals, and rewrite "
        "agents/data/demonstrations.json.gz and agents/data/templates.json.gz",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.c < 1:
        raise UsageError(f"--c must be >= 1, got {args.c}")
    if args.psi >= 1:
        raise UsageError(f"--psi must be below 1 (inputs are in [-1, 1]), got {args.psi}")
    params = tpl.LearnParams(psi=args.psi, c=args.c, delta=args.delta)
    if args.record_defaults:
        return _record_defaults(params)
    if not args.out:
        raise UsageError("--out PATH is required (or --record-defaults)")
    source = args.demos or str(tpl.data_path(tpl.DEFAULT_DEMONSTRATIONS))
    try:
        demos = load_demonstrations(source)
        templates = tpl.learn(demos, params)
    except (DemonstrationError, tpl.TemplateError) as e:
        raise UsageError(str(e)) from None
    _save(templates, args.out)
    _print(templates)
    return 0


def _save(templates: tpl.Templates, out: str) -> None:
    try:
        tpl.save(templates, out)
    except OSError as e:
        raise UsageError(f"cannot write {out}: {e.strerror}") from None


def _print(t: tpl.Templates) -> None:
    s = t.summary()
    print(
        f"demonstrations {s['demonstrations']}  tactics {s['tactics']}  regions {s['regions']}  "
        f"target regions {s['target_regions']}  (paper: 29, 320, 134)"
    )
    print(f"learned in {t.learn_seconds * 1000:.1f} ms")


def _record_defaults(params: tpl.LearnParams) -> int:
    from agents.bis.recording import RecordingPlan, record

    plan = RecordingPlan()
    start = time.perf_counter()
    demos, played = record(plan)
    took = time.perf_counter() - start
    print(
        f"recorded {played} human-model trials against hag in {took:.1f} s; kept {len(demos)} goals"
    )
    demo_path = tpl.data_path(tpl.DEFAULT_DEMONSTRATIONS)
    doc = demonstration_set_json(demos, {"recording": plan.to_json(), "trials_played": played})
    text = json.dumps(doc, separators=(",", ":")).encode("utf-8")
    Path(demo_path).parent.mkdir(parents=True, exist_ok=True)
    with open(demo_path, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0) as f:
        f.write(text)
    # Learn from the file just written, so the shipped templates are exactly its templates.
    templates = tpl.learn(load_demonstrations(demo_path), params)
    out = tpl.data_path(tpl.DEFAULT_TEMPLATES)
    _save(templates, str(out))
    print(f"wrote {demo_path} and {out}")
    _print(templates)
    return 0
