"""BIS decision latency and template learning time (issue 4's performance targets).

Decision = Algorithm 1 sampling + equations 7-12 selection, with the shipped
templates and the paper's parameters (N_S = 20, L_S = 10), from joint states
the BIS striker really meets (recorded while it plays HAG). Run on one core:

    taskset -c 0 .venv/bin/python benchmarks/bench_bis.py [--ab]

Target: p99 under 2 ms. Also printed: the agent's per-tick target test
(``ShapingModel.locate``: eq. 4 and the open-shot case, issue 21), and what the
slowest 1% of decisions have in common (how many passes of Algorithm 1 they
ran, how many steps they sampled), and whether the passes ran compiled
(agents/bis/compiled.py: numba; ``ARENA_BIS_KERNEL=python`` turns it off).
``--ab``: the decision with the compiled passes, with the pass sampler's numpy
passes (agents/bis/sampling.py) and with the general code (``sample_plain``),
interleaved decision by decision in random order, in thread CPU time (less
disturbed by other processes than wall time).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from agents.bis.demonstrations import load_demonstrations
from agents.bis.regions import to_region_coords
from agents.bis.shaping import ShapingModel
from agents.bis.striker import BisStriker
from agents.bis.templates import DEFAULT_DEMONSTRATIONS, data_path, learn, load_default
from agents.bis.variants import relearned, variant_settings
from agents.registry import make_agent
from arena_core.rollout import iter_set
from arena_core.trace import COLUMNS
from arena_core.types import TrialConfig


def states_met(n_trials: int = 3) -> np.ndarray:
    cols = [COLUMNS.index(c) for c in ("striker_obs_own_x", "striker_obs_own_y",
            "striker_obs_own_theta", "striker_obs_opp_x", "striker_obs_opp_y",
            "striker_obs_opp_theta")]  # fmt: skip
    rows: list[list[object]] = []
    cfg = TrialConfig(time_limit_s=20.0)
    for p in iter_set(BisStriker(), make_agent("hag"), n_trials, 0, cfg, keep_annotations=False):
        rows.extend([r[i] for i in cols] for r in p.trace.rows[::10])
    return to_region_coords(np.array(rows, dtype=float))


def main() -> None:
    # The default variant's settings (``bis``), whatever they are.
    params, _, delta = variant_settings(None)
    templates = load_default() if delta is None else relearned(delta)
    model = ShapingModel(templates, params)
    t0 = time.perf_counter()
    model._sampler.wait_compiled()  # loaded in the background: wait, so as to time it
    waited = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    states = states_met()
    for z in states[:50]:  # warm-up
        model.select(model.sample(z, rng))
    if "--ab" in sys.argv:
        ab(model, np.resize(states, (2000, 6)))
        return
    lat, cpu, passes, steps = [], [], [], []
    for z in np.resize(states, (2000, 6)):
        c0, t0 = time.thread_time(), time.perf_counter()
        seqs = model.sample(z, rng)
        model.select(seqs)
        lat.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        passes.append(max((len(q) for q in seqs), default=0))
        steps.append(sum(len(q) for q in seqs))
    ms = np.array(lat) * 1000.0
    cpu_ms = np.array(cpu) * 1000.0
    region = []
    for z in states[:500]:
        t0 = time.perf_counter()
        model.current_region(z)
        region.append(time.perf_counter() - t0)
    target = []
    for z in states[:500]:  # the agent's per-tick target test (eq. 4 and the open shot)
        t0 = time.perf_counter()
        model.locate(z)
        target.append(time.perf_counter() - t0)
    demos = load_demonstrations(data_path(DEFAULT_DEMONSTRATIONS))
    learn_s = []
    for _ in range(5):
        t0 = time.perf_counter()
        learn(demos)
        learn_s.append(time.perf_counter() - t0)
    s = templates.summary()
    print(f"passes compiled (agents/bis/compiled.py): {model._sampler.compiled} "
          f"(waited {waited:.2f} s for the load)")  # fmt: skip
    print(f"templates: {s['demonstrations']} demonstrations, {s['tactics']} tactics, "
          f"{s['regions']} regions, {s['target_regions']} target regions")  # fmt: skip
    print(f"decision (Algorithm 1 + eqs 7-12), {len(ms)} decisions: "
          f"p50 {np.percentile(ms, 50):.3f} ms  p99 {np.percentile(ms, 99):.3f} ms  "
          f"max {ms.max():.3f} ms  (target p99 < 2 ms)")  # fmt: skip
    # Thread CPU time: less disturbed than wall time when other processes share the core.
    print(f"  its thread CPU time: p50 {np.percentile(cpu_ms, 50):.3f} ms  "
          f"p99 {np.percentile(cpu_ms, 99):.3f} ms  mean {cpu_ms.mean():.3f} ms")  # fmt: skip
    slow = cpu_ms >= np.percentile(cpu_ms, 99)
    n_p, n_s = np.array(passes), np.array(steps)
    print(f"  the slowest 1% ({slow.sum()}): {n_p[slow].mean():.1f} passes, {n_s[slow].mean():.0f} "
          f"steps; all: {n_p.mean():.1f} passes, {n_s.mean():.0f} steps, "
          f"{(n_p == model.params.l_s).mean():.0%} of decisions run all L_S passes")  # fmt: skip
    print(f"current region (eq 4): p50 {np.percentile(region, 50) * 1e6:.1f} us")
    print(f"target test per tick (locate, issue 21): p50 {np.percentile(target, 50) * 1e6:.1f} us")
    print(f"template learning from the shipped demonstrations: "
          f"median {np.median(learn_s) * 1000:.1f} ms over {len(learn_s)} runs")  # fmt: skip


def ab(model: ShapingModel, states: np.ndarray) -> None:
    """Thread CPU time a decision: compiled passes, numpy passes, general code, interleaved."""
    sampler = model._sampler
    ways = (
        ["compiled", "numpy passes", "general code"]
        if sampler.compiled
        else ["numpy passes", "general code"]
    )
    order = np.random.default_rng(1)
    cpu: dict[str, list[float]] = {w: [] for w in ways}
    for i, z in enumerate(states):
        for way in order.permutation(ways).tolist():
            sampler.compiled = way == "compiled"
            draw = model.sample_plain if way == "general code" else model.sample
            g = np.random.default_rng(i)  # the same draws for each
            c0 = time.thread_time_ns()
            model.select(draw(z, g))
            cpu[way].append((time.thread_time_ns() - c0) / 1e6)
    sampler.compiled = "compiled" in ways
    for way in ways:
        x = np.array(cpu[way])
        print(f"decision, {way}: thread CPU p50 {np.percentile(x, 50):.3f} ms  "
              f"p99 {np.percentile(x, 99):.3f} ms  mean {x.mean():.3f} ms")  # fmt: skip
    base = np.array(cpu["numpy passes"])
    for way in ways:
        if way != "numpy passes":
            ratio = np.array(cpu[way]) / base
            print(f"  paired ratio ({way} / numpy passes): median {np.median(ratio):.3f}")


if __name__ == "__main__":
    main()
