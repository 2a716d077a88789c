"""The decision's fast paths give the same numbers as the plain ones, bit for bit (issue 21).

Each fast path (docs/bis.md, "Speed": eq. 4 with the striker share precomputed,
Algorithm 1's per-pass target test, eqs. 8-11 on padded arrays, the lined-up
check) is compared with the general code it stands in for, on seeded inputs
that reach every branch (keepers beyond target regions' floors, lined-up and
open shots, a keeper believed not to dive, learned reachability entries).
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.bis.shaping import ShapingModel, Step
from agents.bis.templates import load_default


@pytest.fixture(scope="module")
def model() -> ShapingModel:
    return ShapingModel(load_default())


def _passes(m: ShapingModel, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """States as Algorithm 1 makes them: a tactic's target striker pose, a keeper near it."""
    lined = np.flatnonzero(m._shot_tactics)
    tau = np.where(rng.random(n) < 0.5, rng.choice(lined, n), rng.integers(len(m.dt), size=n))
    keeper = np.column_stack(
        [rng.normal(3.2, 0.1, n), rng.uniform(-0.6, 0.6, n), rng.normal(0.0, 0.3, n)]
    )
    return np.concatenate((m._target_striker[tau], keeper), axis=1), tau


def test_the_whitening_is_lower_triangular(model: ShapingModel) -> None:
    assert model.gauss.split


def test_eq4_given_the_striker_share_is_eq4(model: ShapingModel) -> None:
    rng = np.random.default_rng(21)
    g = model.gauss
    beyond = 0
    for n in (2, 3, 7, 20):
        for _ in range(50):
            states, tau = _passes(model, rng, n)
            fast = g.log_pdf_given(states, model._tactic_sq[tau])
            assert fast.tobytes() == g.log_pdf(states).tobytes()
            beyond += int(np.count_nonzero(g.beyond(states[:, 4])[:, g.one_sided]))
    assert beyond > 0  # the one-sided correction was exercised


@pytest.mark.parametrize("dive", [1.0, 0.4])
def test_the_pass_target_test_is_locate_many(model: ShapingModel, dive: float) -> None:
    rng = np.random.default_rng(5)
    model.dive_belief = dive
    opened = 0
    try:
        for n in (1, 2, 20):
            for _ in range(60):
                states, tau = _passes(model, rng, n)
                fast = model._locate_pass(states, tau)
                plain = model._locate_many(states, tau)
                assert fast.tolist() == plain.tolist()
                opened += int(np.count_nonzero(model.is_target[fast]))
    finally:
        model.dive_belief = 1.0
    assert opened > 0  # some predicted states were open shots


def test_eqs_8_to_11_on_arrays_are_the_posterior() -> None:
    m = ShapingModel(load_default())
    rng = np.random.default_rng(8)
    z = np.array([r.mean for r in m.templates.regions])[3]
    for k in range(40):
        seqs = [q for q in m.sample(z + rng.normal(0.0, 0.1, 6), rng) if q]
        if not seqs:
            continue
        post, reaching = m._posterior_fast(seqs)
        assert post.tobytes() == m.posterior(seqs).tobytes()
        assert reaching == any(m.is_target[q[-1].nxt] for q in seqs)
        s: Step = seqs[0][0]  # learned entries: rd is no longer empty
        m.update_reachability(s.prev, s.tactic, s.nxt, int(rng.integers(m.n_regions)))
        if k == 0:
            assert m.rd


def test_is_lined_is_terms_lined(model: ShapingModel) -> None:
    shot = model.shot
    rng = np.random.default_rng(3)
    theta = rng.uniform(-1.2, 1.2, 4000)
    r, a = rng.uniform(0.0, 0.1, 4000), rng.uniform(0.0, 2 * np.pi, 4000)
    x = shot.mark_x - shot.spot_d * np.cos(theta) + r * np.cos(a)
    y = shot.mark_y - shot.spot_d * np.sin(theta) + r * np.sin(a)
    poses = np.column_stack([x, y, theta])
    lined = [shot.is_lined(p) for p in poses]
    assert lined == shot.terms(poses).lined.tolist()
    assert 0 < sum(lined) < len(lined)
