"""BIS's decisions are bit-identical across speed work on the shaping model (issue 13).

The decision path (eq. 4, Algorithm 1, eqs. 7-12, the updates of eqs. 13-14) was
made faster without changing a single result. ``decisions_stable.json`` holds
digests recorded from the code before that work (commit c6327b1); this test
recomputes them:

- ``model``: the shaping model alone, physics-free. From seeded states near the
  regions: ``locate``, eq. 4's log densities (their exact bytes), the nearest
  shaping region, Algorithm 1's sequences, eq. 12's choice with every
  posterior's exact repr, the fallback's tactic, then eq. 13, eq. 14 and the
  executed-duration update on seeded measurements, so later decisions run on
  learned beliefs.
- ``set``: a seeded set of BIS against a keeper in the simulator; the striker's
  actions of every tick and each trial's outcome (this one also depends on the
  physics being unchanged).

Recorded again for issue 21, which changes decisions on purpose (the target test's
open-shot case, the last shot, the kick retry, the learned keeper beliefs).

To record again (only when a change is meant to alter decisions, and say so):
``.venv/bin/python -m tests.bis.test_decisions_stable``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from agents.bis.shaping import ShapingModel
from agents.bis.striker import BisStriker
from agents.bis.templates import load_default
from agents.bis.variants import relearned, variant_settings
from agents.registry import make_agent
from arena_core.rollout import iter_set
from arena_core.trace import COLUMNS
from arena_core.types import TrialConfig

RECORD = Path(__file__).with_name("decisions_stable.json")
MODEL_CASES = ("default", "no-update", "two-sided", "m8", "exec-dt", "m8+exec-dt", "fine")
SET_CASES = (
    ("default", "hag", 3),
    ("default", "strategic", 2),
    ("mean", "hag", 2),
    ("u3", "hag", 2),
    ("fine", "hag", 2),
    ("m8+exec-dt", "strategic", 2),
)
DECISIONS = 150
STRIKER_ACTION = [COLUMNS.index(f"striker_action_{c}") for c in ("dx", "dy", "dtheta", "kick")]


def _settings(variant: str) -> tuple[ShapingModel, BisStriker]:
    params, execution, delta = variant_settings(None if variant == "default" else variant)
    templates = load_default() if delta is None else relearned(delta)
    return ShapingModel(templates, params), BisStriker(params, execution, templates)


def model_digest(variant: str) -> str:
    m, _ = _settings(variant)
    rng = np.random.default_rng(1313)
    means = np.array([r.mean for r in m.templates.regions])
    h = hashlib.sha256()
    for _ in range(DECISIONS):
        z = means[rng.integers(len(means))] + rng.normal(0.0, 0.2, 6)
        region, ok = m.locate(z)
        h.update(m.gauss.log_pdf(z).tobytes())
        h.update(m.gauss.log_pdf(np.stack([z, z + 0.1])).tobytes())
        h.update(repr((region, ok, m.nearest_shaping_region(z), m.current_region(z))).encode())
        seqs = m.sample(z, rng)
        h.update(repr(seqs).encode())
        choice = m.select(seqs)
        step = m.descend(region)
        h.update(repr((choice, step)).encode())
        if choice is None:
            continue
        s = choice.sequence[0]
        poses = [z[3:] + rng.normal(0.0, 0.1, 3) for _ in range(int(rng.integers(2, 4)))]
        times = sorted(float(t) for t in rng.uniform(0.0, 1.6, len(poses)))
        m.update_responses(s.tactic, poses, times)
        reached = m.locate(z + rng.normal(0.0, 0.3, 6))[0]
        m.update_reachability(s.prev, s.tactic, s.nxt, reached)
        m.update_duration(s.tactic, float(rng.uniform(0.05, 1.5)))
        h.update(repr(m.tactic_probabilities(s.prev).tolist()).encode())
    return h.hexdigest()


def set_digest(variant: str, keeper: str, trials: int) -> str:
    _, striker = _settings(variant)
    h = hashlib.sha256()
    cfg = TrialConfig(time_limit_s=20.0)
    for p in iter_set(striker, make_agent(keeper), trials, 77, cfg, keep_annotations=False):
        h.update(repr([[r[i] for i in STRIKER_ACTION] for r in p.trace.rows]).encode())
        h.update(p.result.outcome.value.encode())
    return h.hexdigest()


def record() -> dict[str, dict[str, str]]:
    return {
        "model": {v: model_digest(v) for v in MODEL_CASES},
        "set": {f"{v} vs {k} x{n}": set_digest(v, k, n) for v, k, n in SET_CASES},
    }


def _recorded() -> dict[str, dict[str, str]]:
    data: dict[str, dict[str, str]] = json.loads(RECORD.read_text(encoding="utf-8"))
    return data


@pytest.mark.parametrize("variant", MODEL_CASES)
def test_model_decisions_are_unchanged(variant: str) -> None:
    assert model_digest(variant) == _recorded()["model"][variant]


@pytest.mark.parametrize(("variant", "keeper", "trials"), SET_CASES)
def test_set_actions_are_unchanged(variant: str, keeper: str, trials: int) -> None:
    recorded = _recorded()["set"][f"{variant} vs {keeper} x{trials}"]
    assert set_digest(variant, keeper, trials) == recorded


def test_the_digest_sees_a_changed_decision() -> None:
    """The digest is not blind: one posterior changed in its last bit changes it."""
    m, _ = _settings("default")
    rng = np.random.default_rng(5)
    z = np.array([r.mean for r in m.templates.regions])[3]
    choice = m.select(m.sample(z, rng))
    assert choice is not None
    bumped = (*choice.posteriors[:-1], float(np.nextafter(choice.posteriors[-1], 2.0)))
    changed = dataclasses.replace(choice, posteriors=bumped)
    assert repr(changed) != repr(choice)


if __name__ == "__main__":
    RECORD.write_text(json.dumps(record(), indent=2) + "\n", encoding="utf-8")
    print(RECORD.read_text(encoding="utf-8"))
