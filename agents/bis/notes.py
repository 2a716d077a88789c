"""What the BIS striker publishes each tick it changes: its region, plan and tactic.

The note is the trial's annotation (the viewer's overlay reads it,
``web/overlays.py``): the current region with its mean and the two 2x2 (x, y)
covariance blocks, whether it is a target, the chosen sequence with its
expected regions, posterior and fallback flag, and the running tactic. The
target regions' indices are sent once per set.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from agents.bis.shaping import Choice, ShapingModel
    from agents.bis.striker import Running


def region_note(
    m: ShapingModel, region: int, choice: Choice | None, running: Running | None, first: bool
) -> dict[str, Any]:
    """The note for the striker in ``region``; ``first``: with the target regions' list."""
    reg = m.templates.regions[region]
    seq = choice.sequence if choice else ()
    note: dict[str, Any] = {
        "region": region,
        "region_mean": [round(float(v), 3) for v in reg.mean],
        "region_cov_striker_xy": _block(reg.cov, 0),
        "region_cov_keeper_xy": _block(reg.cov, 3),
        "in_target": bool(m.is_target[region]),
        "sequence": [s.tactic for s in seq],
        "expected_regions": [s.nxt for s in seq],
        "posterior": None if choice is None else round(choice.posterior, 4),
        "fallback": bool(choice.fallback) if choice else False,
        "tactic": None if running is None else running.step.tactic,
        "expected_next_region": None if running is None else running.step.nxt,
    }
    if first:
        note["targets"] = [int(i) for i in np.flatnonzero(m.is_target)]
    return note


def same_note(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether note a says what b said (the once-sent target list aside)."""
    return all(a.get(k) == b.get(k) for k in a if k != "targets")


def _block(cov: np.ndarray, i: int) -> list[list[float]]:
    return [[round(float(cov[i + r, i + c]), 5) for c in (0, 1)] for r in (0, 1)]
