"""A hand-built set of templates small enough to work the equations by hand.

Regions (region coordinates [x, y, theta, x', y', theta' - pi]):
  0: mean 0, variance 0.01 per axis, tactics 0 and 1;
  1: mean [1, 0, 0, 0, 0, 0], variance 0.25 per axis, tactics 2 and 3;
  2: target, mean [2, 0, 0.2, 0, -0.5, 0], variance 0.01 per axis, no tactics.
Tactics (target states in the field frame, keeper heading pi + coordinate):
  0: from region 0 to striker [1, 0, 0], dt 1.0, responses [[0, 0, 0]], m 2;
  1: from region 0 to striker [2, 0, 0.2], dt 2.0, responses two of [0, -0.25, 0], m 4;
  2: from region 1 to striker [2, 0, 0.2], dt 0.5, responses [[0, -1, 0]], m 1;
     in its demonstration the keeper ended at y' = -0.5 (the only tactic whose
     recorded target state lies in region 2: the tactic graph's one edge there);
  3: from region 1 back to striker [1, 0, 0], dt 1.0, responses [[0, 0, 0]], m 2.
"""

from __future__ import annotations

import math

import numpy as np

from agents.bis.regions import Region
from agents.bis.tactics import Tactic
from agents.bis.templates import Templates


def _joint(striker: list[float], keeper: list[float] | None = None) -> np.ndarray:
    k = keeper or [0.0, 0.0, 0.0]
    return np.array([*striker, k[0], k[1], math.pi + k[2]])


def _tactic(
    to: list[float],
    dt: float,
    responses: list[list[float]],
    m: int,
    keeper_to: list[float] | None = None,
) -> Tactic:
    return Tactic(
        _joint([0.0, 0.0, 0.0]),
        _joint(to, keeper_to),
        np.array([0.5, 0.0, 0.0]),
        dt,
        np.array(responses, dtype=float),
        m,
    )


def small_templates() -> Templates:
    eye = np.eye(6)
    regions = (
        Region(np.zeros(6), 0.01 * eye, (0, 1)),
        Region(np.array([1.0, 0, 0, 0, 0, 0]), 0.25 * eye, (2, 3)),
        Region(np.array([2.0, 0, 0.2, 0, -0.5, 0]), 0.01 * eye, (), target=True),
    )
    tactics = (
        _tactic([1.0, 0.0, 0.0], 1.0, [[0, 0, 0]], 2),
        _tactic([2.0, 0.0, 0.2], 2.0, [[0, -0.25, 0], [0, -0.25, 0]], 4),
        _tactic([2.0, 0.0, 0.2], 0.5, [[0, -1.0, 0]], 1, [0.0, -0.5, 0.0]),
        _tactic([1.0, 0.0, 0.0], 1.0, [[0, 0, 0]], 2),
    )
    return Templates(tactics, regions, demonstrations=1, longest_demo_tactics=4)
