"""The own-pose error's AR(1) filter: equal, bit for bit, to scipy's lfilter it replaces."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from arena_core.sensing import ar1_filter


def test_hand_checked_recursion() -> None:
    # e[-1] = (1, -2, 0); a = 0.5: e[0] = 1 + 0.5 * 1 = 1.5, e[1] = -1 + 0.5 * 1.5 = -0.25;
    # the second column: 0 + 0.5 * -2 = -1, then 4 + 0.5 * -1 = 3.5; the third: 2, then 1.
    drive = np.array([[1.0, 0.0, 2.0], [-1.0, 4.0, 0.0]])
    got = ar1_filter(drive, 0.5, np.array([1.0, -2.0, 0.0]))
    assert got.tolist() == [[1.5, -1.0, 2.0], [-0.25, 3.5, 1.0]]


@pytest.mark.parametrize("seed", range(20))
def test_bit_identical_to_lfilter(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(50):
        a = float(rng.uniform(0.0, 1.0))
        rows = int(rng.integers(0, 70))
        drive = rng.standard_normal((rows, 3)) * float(rng.uniform(0.0, 3.0))
        state = rng.standard_normal(3)
        ref, _ = lfilter([1.0], [1.0, -a], drive, axis=0, zi=(a * state)[None, :])
        got = ar1_filter(drive, a, state)
        assert got.shape == ref.shape
        assert got.view(np.uint64).tolist() == ref.view(np.uint64).tolist()


def test_sensing_does_not_import_scipy_signal() -> None:
    import subprocess
    import sys

    code = "import sys, arena_core.sensing; print('scipy.signal' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
