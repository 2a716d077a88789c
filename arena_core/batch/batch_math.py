"""The batch's array arithmetic, exact to the scalar core's: numpy's trigonometry
where it is the C library's (checked on import), ``math.hypot`` mapped, ``wrap``,
``clip1`` and ``sanitize_actions``."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from arena_core import chipmunk
from arena_core.types import (
    Outcome,
)

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_BLOCK = 64  # ticks of sensing noise drawn at once (sensing.py)
_WHITE = 7
_COLS = _WHITE + 3
_MIN_COS = 1e-6  # metrics.d_star
OBS_WIDTH = 13
ACTION_WIDTH = 5
_OUTCOMES = tuple(Outcome)
_hypot = math.hypot
get_position = chipmunk.get_position
get_angle = chipmunk.get_angle
get_velocity = chipmunk.get_velocity
set_velocity = chipmunk.set_velocity
set_angular_velocity = chipmunk.set_angular_velocity


def _numpy_trig_is_exact() -> bool:
    """Whether numpy's float64 trigonometry gives ``math``'s values (the same libm)."""
    x = np.random.default_rng(1).uniform(-8.0, 8.0, 4096)
    y = np.random.default_rng(2).uniform(-8.0, 8.0, 4096)
    xs, ys = x.tolist(), y.tolist()
    pairs: list[tuple[Any, Callable[[float], float]]] = [
        (np.sin, math.sin),
        (np.cos, math.cos),
        (np.tan, math.tan),
    ]
    for f, g in pairs:
        if f(x).tolist() != [g(v) for v in xs]:
            return False
    return bool(
        np.arctan2(y, x).tolist() == [math.atan2(a, b) for a, b in zip(ys, xs, strict=True)]
    )


NUMPY_TRIG_EXACT = _numpy_trig_is_exact()


def _mapped(f: Callable[..., float]) -> Callable[..., np.ndarray]:
    def g(*arrays: np.ndarray) -> np.ndarray:
        return np.array(list(map(f, *(a.tolist() for a in arrays))), dtype=np.float64)

    return g


if NUMPY_TRIG_EXACT:
    sin: Callable[..., np.ndarray] = np.sin
    cos: Callable[..., np.ndarray] = np.cos
    tan: Callable[..., np.ndarray] = np.tan
    atan2: Callable[..., np.ndarray] = np.arctan2
else:  # pragma: no cover - a numpy with its own trigonometry (SVML on AVX-512)
    sin, cos, tan, atan2 = (
        _mapped(math.sin),
        _mapped(math.cos),
        _mapped(math.tan),
        _mapped(math.atan2),
    )
hypot = _mapped(math.hypot)


def wrap(a: np.ndarray) -> np.ndarray:
    """``geometry.wrap_angle`` of each value: the same operations."""
    w = np.fmod(a + _PI, _TWO_PI)
    w = np.where(w <= 0.0, w + _TWO_PI, w)
    return w - _PI


def clip1(v: np.ndarray) -> np.ndarray:
    """The agents' ``_clip`` of each value (NaN gives 1.0, as there)."""
    m = np.where(v < 1.0, v, 1.0)
    return np.where(m > -1.0, m, -1.0)


def sanitize_actions(a: np.ndarray) -> np.ndarray:
    """``sanitize_action`` of each row of an (m, 5) array, as floats: dx, dy, dtheta in
    [-1, 1] (non-finite 0), kick 1.0 or 0.0 (any non-zero presses, NaN too, as ``bool``),
    dive -1.0, 0.0 or 1.0 (anything else 0)."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != ACTION_WIDTH:
        raise ValueError(f"actions must be an (n, {ACTION_WIDTH}) array, not {a.shape}")
    out = np.empty_like(a)
    v = a[:, :3]
    v = np.where(np.isfinite(v), v, 0.0)
    out[:, :3] = np.where(v < -1.0, -1.0, np.where(v > 1.0, 1.0, v))
    out[:, 3] = a[:, 3] != 0.0
    d = a[:, 4]
    out[:, 4] = np.where((d == 1.0) | (d == -1.0), d, 0.0) + 0.0  # -0.0 -> 0.0
    return out
