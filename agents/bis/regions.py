"""Shaping regions (section 3.2.2, equation 2) and target regions (equation 15).

rho = <mu, Sigma, {tau}>: a normal distribution over joint states plus the
tactics invoked from it.

Coordinates. Regions live in "region coordinates" of a joint state,
``[x, y, theta, x', y', theta' - pi]`` with both headings wrapped to (-pi, pi]:
the keeper faces the striker (theta' near pi), so measuring its heading from pi
keeps a keeper turned slightly either way together instead of at +-pi.

Distance d(.,.) on joint states (the paper leaves it open): Euclidean after
dividing each coordinate by a scale, ``SCALES`` = 0.10 m for the four
positions, 0.15 rad for the striker's heading and 0.50 rad for the keeper's.
So 10 cm of either robot counts as much as 0.15 rad of the striker's aim
(about 20 cm at the goal line from the mark), and the keeper's heading, which
says little about the interaction, counts little.

Grouping: complete-linkage agglomerative clustering (scipy) cut at delta, so
every pair of tactics in a group is within delta of each other, which is the
paper's condition. Each group's input states give mu and Sigma; Sigma is the
maximum-likelihood covariance (divided by n, not n - 1) plus
``REG_FRACTION**2 * SCALES**2`` on the diagonal, so a one-tactic group is still a
proper normal distribution, half a scale wide.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import pdist

from agents.bis.tactics import Tactic

SCALES = np.array([0.10, 0.10, 0.15, 0.10, 0.10, 0.50])
DELTA = 1.5
REG_FRACTION = 0.5


@dataclass(frozen=True, slots=True)
class Region:
    mean: np.ndarray  # (6,) region coordinates
    cov: np.ndarray  # (6, 6)
    tactics: tuple[int, ...]  # indices into the template's tactic list
    target: bool = False


def to_region_coords(joint: np.ndarray) -> np.ndarray:
    """Joint states (..., 6) in the field frame to region coordinates (see module doc)."""
    z = np.array(joint, dtype=float, copy=True)
    z[..., 2] = np.remainder(z[..., 2] + math.pi, 2.0 * math.pi) - math.pi
    z[..., 5] = np.remainder(z[..., 5], 2.0 * math.pi) - math.pi
    return z


def wrap_coords(z: np.ndarray) -> np.ndarray:
    """Region coordinates with both headings brought back into [-pi, pi) (after adding moves)."""
    out = np.array(z, dtype=float, copy=True)
    out[..., [2, 5]] = np.remainder(out[..., [2, 5]] + math.pi, 2.0 * math.pi) - math.pi
    return out


def distance(a: np.ndarray, b: np.ndarray, scales: np.ndarray = SCALES) -> float:
    """d(.,.) between two joint states in region coordinates."""
    return float(np.linalg.norm((np.asarray(a) - np.asarray(b)) / scales))


def complete_linkage_groups(
    points: np.ndarray, delta: float, scales: np.ndarray = SCALES
) -> list[np.ndarray]:
    """Groups of row indices such that every pair in a group is closer than delta.

    fcluster's "distance" criterion keeps merges of height <= t; cutting just
    below delta makes the paper's strict "< delta".
    """
    n = len(points)
    if n == 0:
        return []
    if n == 1:
        return [np.array([0])]
    z = linkage(pdist(np.asarray(points) / scales), method="complete")
    labels = fcluster(z, t=float(np.nextafter(delta, 0.0)), criterion="distance")
    return [np.flatnonzero(labels == k) for k in np.unique(labels)]


def gaussian(
    points: np.ndarray, scales: np.ndarray = SCALES, reg_fraction: float = REG_FRACTION
) -> tuple[np.ndarray, np.ndarray]:
    """Mean and regularised covariance of (n, 6) region-coordinate points."""
    mean = points.mean(axis=0)
    centred = points - mean
    cov = centred.T @ centred / len(points)
    cov += np.diag((reg_fraction * scales) ** 2)
    return mean, cov


def shaping_regions(
    tactics: Sequence[Tactic],
    delta: float = DELTA,
    scales: np.ndarray = SCALES,
    reg_fraction: float = REG_FRACTION,
) -> list[Region]:
    """ISR: one region per complete-linkage group of tactic input states."""
    inputs = to_region_coords(np.array([t.input_state for t in tactics]).reshape(-1, 6))
    regions = []
    for group in complete_linkage_groups(inputs, delta, scales):
        mean, cov = gaussian(inputs[group], scales, reg_fraction)
        regions.append(Region(mean, cov, tuple(int(i) for i in group)))
    return regions


def satisfies_eq15(mean: np.ndarray, penalty_mark: tuple[float, float], reach: float) -> bool:
    """Equation 15: striker within ``reach`` of the mark, theta * y' < 0."""
    d = math.hypot(mean[0] - penalty_mark[0], mean[1] - penalty_mark[1])
    return d < reach and mean[2] * mean[4] < 0.0


def final_target_regions(
    tactics: Sequence[Tactic],
    delta: float = DELTA,
    scales: np.ndarray = SCALES,
    reg_fraction: float = REG_FRACTION,
) -> list[Region]:
    """Clusters of the target states of demonstrations' last tactics (the kick states)."""
    finals = [t.target_state for t in tactics if t.last]
    if not finals:
        return []
    pts = to_region_coords(np.array(finals).reshape(-1, 6))
    out = []
    for group in complete_linkage_groups(pts, delta, scales):
        mean, cov = gaussian(pts[group], scales, reg_fraction)
        out.append(Region(mean, cov, ()))
    return out


def with_targets(
    isr: Sequence[Region],
    finals: Sequence[Region],
    penalty_mark: tuple[float, float],
    reach: float,
) -> list[Region]:
    """All regions, ISR then the final-state clusters; TR is the clusters that satisfy eq. 15.

    The paper obtains TR by clustering the target states of the last tactics
    and characterises it by equation 15; a shaping region is not a target
    merely because its mean satisfies equation 15 (many are states passed
    through on the way, with the keeper barely off-centre). A final-state
    cluster failing equation 15 is kept as an ordinary region.
    """
    out = [Region(r.mean, r.cov, r.tactics, False) for r in isr]
    out += [
        Region(r.mean, r.cov, r.tactics, satisfies_eq15(r.mean, penalty_mark, reach))
        for r in finals
    ]
    return out
