"""Segmentation into tactics (equation 1) on synthetic input streams."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.bis.demonstrations import Demonstration
from agents.bis.tactics import bound, boundaries, extract_tactics, input_bands, segment_count


def demo_from(inputs: list[list[float]], dt: float = 0.5, keeper_vy: float = 0.1) -> Demonstration:
    a = np.array(inputs, dtype=float)
    m = len(a)
    t = np.arange(m) * dt
    striker = np.column_stack([np.linspace(2.7, 3.0, m), np.zeros(m), np.zeros(m)])
    keeper = np.column_stack([np.full(m, 4.38), keeper_vy * t, np.full(m, math.pi)])
    return Demonstration(t, striker, keeper, a, None, True)


def test_bands_treat_psi_itself_as_noise() -> None:
    got = input_bands(np.array([[0.41, 0.4, -0.4, -0.41]]))
    assert got.tolist() == [[1, 0, 0, -1]]


def test_a_new_tactic_starts_when_any_input_crosses_psi() -> None:
    #        dx    dy    dth  kick
    rows = [
        [0.0, 0.0, 0.0, 0],  # 0  tactic 0: all quiet
        [0.1, 0.0, 0.0, 0],  # 1  noise below psi: same tactic
        [0.9, 0.0, 0.0, 0],  # 2  dx crosses +psi: tactic 1
        [0.8, 0.3, 0.0, 0],  # 3  dy moves but stays below psi
        [0.8, 0.0, -0.7, 0],  # 4  dtheta crosses -psi: tactic 2
        [-0.8, 0.0, -0.7, 0],  # 5  dx from above +psi to below -psi: tactic 3
        [0.0, 0.0, 0.0, 0],  # 6  everything back to noise: tactic 4
        [0.0, 0.0, 0.0, 1],  # 7  kick pressed: the last row, where the last tactic ends
    ]
    assert boundaries(np.array(rows, dtype=float)) == [0, 2, 4, 5, 6, 7]
    tactics = extract_tactics(demo_from(rows))
    assert len(tactics) == 5
    assert [t.dt for t in tactics] == pytest.approx([1.0, 1.0, 0.5, 0.5, 0.5])
    # Mean action over the tactic's rows: tactic 1 holds rows 2 and 3.
    assert tactics[1].action.tolist() == pytest.approx([0.85, 0.15, 0.0])
    assert tactics[-1].last and not any(t.last for t in tactics[:-1])
    # Input and target states are the joint states at the boundaries.
    assert tactics[1].input_state[0] == pytest.approx(2.7 + 0.3 * 2 / 7)
    assert tactics[1].target_state[0] == pytest.approx(2.7 + 0.3 * 4 / 7)


def test_inputs_hovering_at_the_threshold() -> None:
    # Sitting exactly on psi is noise: one tactic for the whole stream.
    flat = [[0.4, -0.4, 0.4, 0]] * 10
    assert boundaries(np.array(flat, dtype=float)) == [0, 9]
    # Dithering across it starts a tactic at every crossing, as the rule says.
    dither = [[0.39 if i % 2 == 0 else 0.41, 0.0, 0.0, 0] for i in range(6)]
    assert boundaries(np.array(dither, dtype=float)) == [0, 1, 2, 3, 4, 5]
    # A kick press on the last row only ends the last tactic.
    assert boundaries(np.array([[0.0, 0, 0, 0], [0.0, 0, 0, 0], [0.0, 0, 0, 1]])) == [0, 2]


def test_responses_one_per_second_and_bounded() -> None:
    # 11 rows at 0.25 s: one tactic of 2.5 s; keeper walks +0.1 m/s in y.
    rows = [[0.9, 0.0, 0.0, 0]] * 10 + [[0.9, 0.0, 0.0, 1]]
    (t,) = extract_tactics(demo_from(rows, dt=0.25), c=2.0)
    assert t.dt == pytest.approx(2.5)
    # ceil(2.5 / 1) = 3 segments (1 s, 1 s, 0.5 s), each normalised per second: 0.1 m/s.
    assert t.responses.shape == (3, 3)
    np.testing.assert_allclose(t.responses[:, 1], [0.1, 0.1, 0.1], atol=1e-9)
    assert t.bound == 5  # ceil(2 * 2.5 / 1)


def test_demonstration_is_cut_at_the_kick() -> None:
    rows = [[0.9, 0, 0, 0], [0.9, 0, 0, 1], [0.0, 0, 0, 0], [0.9, 0, 0, 0]]
    tactics = extract_tactics(demo_from(rows))
    assert len(tactics) == 1 and tactics[0].dt == pytest.approx(0.5)


def test_bound_and_segment_count() -> None:
    assert segment_count(2.0) == 2 and segment_count(2.01) == 3 and segment_count(0.02) == 1
    assert bound(0.3, 1.0) == 1 and bound(2.5, 2.0) == 5
