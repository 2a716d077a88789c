"""The BIS overlay reader: covariance ellipses (hand-checked) and tolerance of any input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from web.overlays import BisOverlay, covariance_ellipse, read_bis_annotation


def test_axis_aligned_ellipse() -> None:
    # cov = diag(4, 1): standard deviations 2 (along x) and 1; one sigma out.
    e = covariance_ellipse((1.0, -1.0), [[4.0, 0.0], [0.0, 1.0]], n_sigma=1.0)
    assert (e.a, e.b) == pytest.approx((2.0, 1.0))
    assert e.angle == pytest.approx(0.0)
    assert e.centre == (1.0, -1.0)


def test_tilted_ellipse() -> None:
    # cov = [[2, 1], [1, 2]] has eigenvalues 3 (eigenvector (1, 1)/sqrt 2) and 1
    # (eigenvector (1, -1)/sqrt 2). Two sigma out: semi-axes 2*sqrt(3) = 3.4641
    # and 2*1 = 2, the long one at 45 degrees.
    e = covariance_ellipse((0.0, 0.0), [[2.0, 1.0], [1.0, 2.0]], n_sigma=2.0)
    assert e.a == pytest.approx(2 * math.sqrt(3))
    assert e.b == pytest.approx(2.0)
    assert e.angle == pytest.approx(math.pi / 4)


def test_bad_covariances_are_refused() -> None:
    with pytest.raises(ValueError, match="2x2"):
        covariance_ellipse((0, 0), [[1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="semi-definite"):
        covariance_ellipse((0, 0), [[1.0, 0.0], [0.0, -1.0]])
    with pytest.raises(ValueError, match="finite"):
        covariance_ellipse((0, 0), [[math.nan, 0.0], [0.0, 1.0]])


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.05, 3.0),
    st.floats(0.05, 3.0),
    st.floats(-math.pi, math.pi),
    st.floats(0.5, 3.0),
)
def test_ellipse_points_lie_at_n_sigma(s1: float, s2: float, rot: float, k: float) -> None:
    """Every drawn point is exactly k standard deviations out (Mahalanobis distance k)."""
    r = np.array([[math.cos(rot), -math.sin(rot)], [math.sin(rot), math.cos(rot)]])
    cov = r @ np.diag([s1**2, s2**2]) @ r.T
    e = covariance_ellipse((0.3, -0.2), cov.tolist(), n_sigma=k)
    d = e.points(24) - np.array([0.3, -0.2])
    maha = np.einsum("ni,ij,nj->n", d, np.linalg.inv(cov), d)
    assert np.allclose(np.sqrt(maha), k, rtol=1e-6)


JOINT_MEAN = [3.0, 0.1, 0.2, 4.38, -0.2, 0.0]
JOINT_COV = np.diag([0.04, 0.01, 0.1, 0.0025, 0.09, 0.2]).tolist()


def test_joint_region_splits_into_striker_and_keeper_marginals() -> None:
    # Joint state [x, y, theta, x', y', theta'] (agents/bis/tactics.py): the striker's
    # (x, y) marginal has sd (0.2, 0.1), the keeper's (0.05, 0.3); two sigma out.
    o = read_bis_annotation({"current_region": {"id": 3, "mean": JOINT_MEAN, "cov": JOINT_COV}})
    assert o.current is not None and o.current.label == "3"
    s, k = o.current.striker, o.current.keeper
    assert s is not None and k is not None
    assert s.centre == (3.0, 0.1) and (s.a, s.b) == pytest.approx((0.4, 0.2))
    assert k.centre == (4.38, -0.2) and (k.a, k.b) == pytest.approx((0.6, 0.1))
    assert abs(k.angle) == pytest.approx(math.pi / 2)  # the keeper's spread is along y


def test_regions_by_index_targets_and_plan() -> None:
    data = {
        "regions": [
            {"mean": JOINT_MEAN, "cov": JOINT_COV},
            {"mean": [3.1, 0.0, -0.3, 4.38, 0.3, 0.0], "cov": JOINT_COV},
        ],
        "region": 0,
        "target_regions": [1],
        "expected_next_region": 1,
        "plan": [
            {"name": "turn-left", "target": [3.0, 0.1, 0.4, 4.38, 0.2, 0.0]},
            {
                "name": "shoot-right",
                "target": {"striker": [3.05, 0.0, -0.3], "keeper": {"x": 4.38, "y": 0.35}},
            },
        ],
    }
    o = read_bis_annotation(data)
    assert o.current is not None and o.current.striker is not None
    assert o.current.striker.centre == (3.0, 0.1)
    assert len(o.targets) == 1 and o.targets[0].keeper is not None
    assert o.targets[0].keeper.centre == (4.38, 0.3)
    assert o.expected_next is not None
    assert [p.label for p in o.plan] == ["turn-left", "shoot-right"]
    assert o.plan[0].striker == (3.0, 0.1) and o.plan[0].keeper == (4.38, 0.2)
    assert o.plan[1].striker == (3.05, 0.0) and o.plan[1].keeper == (4.38, 0.35)


def test_named_dimensions_are_used() -> None:
    o = read_bis_annotation(
        {
            "dims": ["keeper_y", "striker_x", "striker_y", "keeper_x"],
            "region": {"mean": [0.5, 3.0, 0.1, 4.4]},
        }
    )
    assert o.current is not None and o.current.keeper is not None and o.current.striker is not None
    assert o.current.keeper.centre == (4.4, 0.5)
    assert o.current.striker.centre == (3.0, 0.1)


JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda kids: (
        st.lists(kids, max_size=6) | st.dictionaries(st.text(max_size=12), kids, max_size=6)
    ),
    max_leaves=40,
)
KEYS = st.sampled_from(
    [
        "region",
        "current_region",
        "regions",
        "target_regions",
        "plan",
        "expected_next_region",
        "mean",
        "cov",
        "dims",
    ]
)


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(KEYS, JSON, max_size=6) | JSON)
def test_reader_never_raises(data: object) -> None:
    assert isinstance(read_bis_annotation(data), BisOverlay)


def test_the_bis_agents_own_annotation() -> None:
    # The keys agents/bis/striker.py writes: the current region's mean in region
    # coordinates and its two (x, y) covariance blocks; other regions by index,
    # resolved through the templates' region table.
    table = {
        "4": {"mean": [3.1, 0.2, 0.3, 4.36, -0.25, 0.0], "cov": JOINT_COV},
        "7": {"mean": [3.2, -0.1, -0.3, 4.36, 0.3, 0.0], "cov": JOINT_COV},
    }
    note = {
        "region": 2,
        "region_mean": [3.0, 0.0, 0.1, 4.36, 0.05, 0.0],
        "region_cov_striker_xy": [[0.01, 0.0], [0.0, 0.0025]],
        "region_cov_keeper_xy": [[0.0004, 0.0], [0.0, 0.01]],
        "in_target": False,
        "sequence": [11, 12],
        "expected_regions": [4, 7],
        "posterior": 0.4321,
        "fallback": False,
        "tactic": 11,
        "expected_next_region": 4,
        "targets": [7],
    }
    o = read_bis_annotation(note, regions=table)
    assert o.current is not None and o.current.striker is not None and o.current.keeper is not None
    # Striker block: sd 0.1 and 0.05, two sigma out -> 0.2 and 0.1.
    assert o.current.striker.centre == (3.0, 0.0)
    assert (o.current.striker.a, o.current.striker.b) == pytest.approx((0.2, 0.1))
    assert o.current.keeper.centre == (4.36, 0.05)
    assert o.expected_next is not None and o.expected_next.striker is not None
    assert o.expected_next.striker.centre == (3.1, 0.2)
    assert [t.label for t in o.targets] == ["7"]
    assert [p.label for p in o.plan] == ["t11>4", "t12>7"]
    assert o.plan[1].keeper == (4.36, 0.3)
    assert o.text == "region 2 · tactic 11 · P 0.43"
    # Without the table the regions named by index are left out, the rest still drawn.
    bare = read_bis_annotation(note)
    assert bare.current is not None and bare.targets == () and bare.expected_next is None
    assert [p.label for p in bare.plan] == ["t11>4", "t12>7"] and bare.plan[0].striker is None
