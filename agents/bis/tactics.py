"""Interaction shaping tactics (section 3.2.1, equation 1).

tau = <is, ts, a, dt, {r}>: a near-constant input held for dt seconds, from the
joint input state ``is`` to the joint target state ``ts``, with the keeper's
expected responses {r}. Joint states are ``[x, y, theta, x', y', theta']``
(striker, then keeper) in the field frame.

Segmentation: each input lies in one of three bands, above +psi, below -psi,
or between (noise). A new tactic starts at a row where any input changes band;
a tactic lasts while every input stays in its band. An input exactly at +-psi
is in the middle band ("below which recorded values are treated as noise", so
psi itself is not above it). The kick button is a fourth input (0 or 1), so a
press starts a tactic; demonstrations are cut at the first press
(``Demonstration.until_kick``), so a demonstration's last tactic ends at the
kick and its target state is the state the demonstrator shot from.

Responses: the tactic interval is cut into ceil(dt / n_bar) segments of n_bar
(the last one shorter); each gives the keeper's change of pose over the
segment, normalised to a change per n_bar (equation 13 over a full segment).
At most m = ceil(c * dt / n_bar) are kept; as c >= 1 the initial set never
exceeds the bound.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agents.bis.demonstrations import Demonstration

PSI = 0.4
N_BAR = 1.0
C_BOUND = 2.0


@dataclass(frozen=True, slots=True)
class Tactic:
    """One tactic. ``responses`` is (k, 3): keeper ``[dx, dy, dtheta]`` per n_bar seconds."""

    input_state: np.ndarray  # (6,)
    target_state: np.ndarray  # (6,)
    action: np.ndarray  # (3,) mean [dx, dy, dtheta] over the tactic
    dt: float
    responses: np.ndarray
    bound: int  # m
    demo: int = -1  # index of the demonstration it came from
    last: bool = False  # the demonstration's last tactic (ends at the kick)


def input_bands(inputs: np.ndarray, psi: float = PSI) -> np.ndarray:
    """(M, k) band per input: +1 above psi, -1 below -psi, 0 in between."""
    return np.where(inputs > psi, 1, np.where(inputs < -psi, -1, 0)).astype(np.int8)


def boundaries(inputs: np.ndarray, psi: float = PSI) -> list[int]:
    """Row indices where tactics start, plus the last row (where the last one ends)."""
    bands = input_bands(inputs, psi)
    changed = np.flatnonzero(np.any(bands[1:] != bands[:-1], axis=1)) + 1
    last = len(inputs) - 1
    return [0, *(int(i) for i in changed if i < last), last]


def bound(dt: float, c: float = C_BOUND, n_bar: float = N_BAR) -> int:
    """m = ceil(c * dt / n_bar), at least 1."""
    return max(1, math.ceil(c * dt / n_bar - 1e-9))


def segment_count(dt: float, n_bar: float = N_BAR) -> int:
    """ceil(dt / n_bar), at least 1 (with a tolerance so 2.0 / 1.0 is 2, not 3)."""
    return max(1, math.ceil(dt / n_bar - 1e-9))


def keeper_change(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """b - a for keeper poses, heading difference wrapped to (-pi, pi]."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    d[..., 2] = np.remainder(d[..., 2] + math.pi, 2.0 * math.pi) - math.pi
    return d


def initial_responses(
    times: np.ndarray, keeper: np.ndarray, t_s: float, t_e: float, n_bar: float = N_BAR
) -> np.ndarray:
    """Candidate responses of section 3.2.1, one per n_bar segment of [t_s, t_e]."""
    n = segment_count(t_e - t_s, n_bar)
    edges = [t_s + i * n_bar for i in range(n)] + [t_e]
    rows = [min(int(np.searchsorted(times, t - 1e-9)), len(times) - 1) for t in edges]
    out = []
    for i in range(n):
        span = times[rows[i + 1]] - times[rows[i]]
        if span <= 0:
            out.append(np.zeros(3))
            continue
        out.append(keeper_change(keeper[rows[i]], keeper[rows[i + 1]]) * (n_bar / span))
    return np.array(out, dtype=float).reshape(-1, 3)


def extract_tactics(
    demo: Demonstration,
    psi: float = PSI,
    c: float = C_BOUND,
    n_bar: float = N_BAR,
    demo_index: int = -1,
) -> list[Tactic]:
    """The tactics of one demonstration, in order (equation 1)."""
    d = demo.until_kick()
    cuts = boundaries(d.inputs, psi)
    joint = d.joint
    out = []
    for k, (s, e) in enumerate(itertools.pairwise(cuts)):
        t_s, t_e = float(d.times[s]), float(d.times[e])
        dt = t_e - t_s
        out.append(
            Tactic(
                input_state=joint[s].copy(),
                target_state=joint[e].copy(),
                action=d.inputs[s:e, :3].mean(axis=0),
                dt=dt,
                responses=initial_responses(d.times, d.keeper, t_s, t_e, n_bar),
                bound=bound(dt, c, n_bar),
                demo=demo_index,
                last=k == len(cuts) - 2,
            )
        )
    return out


def extract_all(
    demos: Sequence[Demonstration], psi: float = PSI, c: float = C_BOUND, n_bar: float = N_BAR
) -> list[Tactic]:
    return [t for i, d in enumerate(demos) for t in extract_tactics(d, psi, c, n_bar, i)]
