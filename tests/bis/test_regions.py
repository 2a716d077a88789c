"""Shaping regions (equation 2), the distance, and target regions (equation 15)."""

from __future__ import annotations

import itertools
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from agents.bis.regions import (
    SCALES,
    complete_linkage_groups,
    distance,
    gaussian,
    satisfies_eq15,
    to_region_coords,
    wrap_coords,
)


def test_region_coordinates_measure_keeper_heading_from_pi() -> None:
    z = to_region_coords(np.array([3.0, 0.1, 0.2, 4.3, -0.2, -math.pi + 0.1]))
    assert z[5] == np_approx(0.1)
    assert to_region_coords(np.array([0, 0, 0, 0, 0, math.pi]))[5] == np_approx(0.0)
    assert wrap_coords(np.array([0, 0, 3.0 + 0.5, 0, 0, -3.5]))[2] == np_approx(3.5 - 2 * math.pi)


def np_approx(v: float) -> object:
    import pytest

    return pytest.approx(v, abs=1e-12)


def test_distance_weights() -> None:
    # 10 cm of the striker's x and 0.15 rad of its heading each count 1: sqrt(2).
    a = np.zeros(6)
    b = np.array([0.1, 0, 0.15, 0, 0, 0])
    assert distance(a, b) == np_approx(math.sqrt(2))
    assert distance(a, np.array([0, 0, 0, 0, 0, 0.5])) == np_approx(1.0)


@settings(max_examples=60, deadline=None)
@given(
    pts=hnp.arrays(np.float64, st.tuples(st.integers(1, 40), st.just(6)),
                   elements=st.floats(-1.0, 1.0)),
    delta=st.floats(0.05, 5.0),
)  # fmt: skip
def test_complete_linkage_all_pairs_within_delta(pts: np.ndarray, delta: float) -> None:
    groups = complete_linkage_groups(pts, delta)
    assert sorted(int(i) for g in groups for i in g) == list(range(len(pts)))
    for g in groups:
        for i, j in itertools.combinations(g, 2):
            assert distance(pts[i], pts[j], SCALES) < delta


def test_groups_separate_far_states() -> None:
    pts = np.array([[0, 0, 0, 0, 0, 0], [0.01, 0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0, 0]])
    groups = sorted(sorted(g.tolist()) for g in complete_linkage_groups(pts, 1.0))
    assert groups == [[0, 1], [2]]


def test_covariance_is_regularised() -> None:
    mean, cov = gaussian(np.zeros((1, 6)))
    assert mean.tolist() == [0.0] * 6
    assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_eq15() -> None:
    mark = (3.2, 0.0)
    # d = hypot(0.1, 0.1) = 0.1414 < 0.19 and 0.3 * -0.2 = -0.06 < 0: a target.
    assert satisfies_eq15(np.array([3.3, 0.1, 0.3, 4.38, -0.2, 0]), mark, 0.19)
    # Keeper on the side the striker faces: 0.3 * 0.2 > 0.
    assert not satisfies_eq15(np.array([3.3, 0.1, 0.3, 4.38, 0.2, 0]), mark, 0.19)
    # 0.2 m from the mark is beyond 0.19 m.
    assert not satisfies_eq15(np.array([3.0, 0.0, 0.3, 4.38, -0.2, 0]), mark, 0.19)
