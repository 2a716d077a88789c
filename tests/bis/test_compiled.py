"""Algorithm 1's compiled passes (agents/bis/compiled.py) are the numpy passes, bit for bit.

Issue 21's latency: with numba installed, ``PassSampler`` runs every pass in one
compiled call. These tests compare it with the numpy passes it replaces (the
same sampler with ``compiled`` off) and with ``sample_plain``: the sequences,
their Step type, and the generator's state after each decision, through the
belief updates that change the tables, with a keeper believed to dive and not.
The products whose rounding depends on the machine are checked before the
compiled passes are used (``kernel_agrees``); a test shows that check can say
no. The compiled module loads in a background thread (``sampling.kernel``): the
numpy passes decide until it is there, so these tests wait for it.
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

from agents.bis import compiled, sampling
from agents.bis.shaping import ShapingModel, ShapingParams, Step
from agents.bis.templates import load_default

needs_numba = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed, or ARENA_BIS_KERNEL=python"
)


def _model(params: ShapingParams | None = None) -> ShapingModel:
    m = ShapingModel(load_default(), params)
    assert m._sampler.wait_compiled(timeout=120.0)
    return m


def _states(m: ShapingModel, rng: np.random.Generator, n: int) -> np.ndarray:
    """Joint states near the regions' means (shaping and target regions alike)."""
    means = np.array([r.mean for r in m.templates.regions])
    return means[rng.integers(len(means), size=n)] + rng.normal(0.0, 0.08, (n, 6))


def _compare(m: ShapingModel, zs: np.ndarray, seed: int, start: int | None = None) -> int:
    """Compiled == numpy passes == plain, and the generators end alike; returns the steps."""
    s = m._sampler
    steps = 0
    for i, z in enumerate(zs):
        g = [np.random.default_rng([seed, i]) for _ in range(3)]
        s.compiled = True
        fast = m.sample(z, g[0], start)
        s.compiled = False
        numpy_passes = m.sample(z, g[1], start)
        s.compiled = True
        plain = m.sample_plain(z, g[2], start)
        assert fast == numpy_passes == plain
        assert all(type(st) is Step for q in fast for st in q)
        assert g[0].bit_generator.state == g[1].bit_generator.state == g[2].bit_generator.state
        steps += sum(len(q) for q in fast)
    return steps


@needs_numba
def test_the_compiled_passes_are_taken_when_numba_is_there(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ARENA_BIS_KERNEL", raising=False)
    m = _model()
    called = []
    run = m._sampler._run

    def spy(*args: object) -> None:
        called.append(1)
        run(*args)

    m._sampler._run = spy
    z = np.array([r.mean for r in m.templates.regions])[int(np.flatnonzero(m._extendable)[0])]
    assert any(m.sample(z, np.random.default_rng(0)))
    assert called == [1]  # one compiled call for the whole decision


def test_arena_bis_kernel_python_turns_it_off(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ARENA_BIS_KERNEL", "python")
    assert not compiled.enabled()
    m = ShapingModel(load_default())
    assert m._sampler.supports and not m._sampler.wait_compiled(timeout=5.0)
    z = np.array([r.mean for r in m.templates.regions])[int(np.flatnonzero(m._extendable)[0])]
    assert any(m.sample(z, np.random.default_rng(0)))
    assert not m._sampler.compiled


@needs_numba
@pytest.mark.parametrize("dive", [1.0, 0.4])
def test_the_compiled_passes_make_the_numpy_sequences(dive: float) -> None:
    """Through eq. 14 (the tactic CDFs), eq. 13 (the response counts and the reach gain,
    so the walk), and a keeper believed not to dive (the shot test's four edges)."""
    m = _model()
    m.dive_belief = dive
    rng = np.random.default_rng(21)
    full = 0
    for round_ in range(4):
        zs = _states(m, rng, 30)
        assert _compare(m, zs, round_) > 0
        full += sum(
            max(len(q) for q in m.sample(z, np.random.default_rng(i))) == m.params.l_s
            for i, z in enumerate(zs)
        )
        for z in zs[:6]:
            seqs = [q for q in m.sample(z, rng) if q]
            if not seqs:
                continue
            st = seqs[0][0]
            m.update_reachability(st.prev, st.tactic, st.nxt, int(rng.integers(m.n_regions)))
            poses = [np.array([3.2, 0.0, 0.0]), np.array([3.2, rng.normal(0, 0.2), 0.1])]
            m.update_responses(st.tactic, poses, [0.0, 1.0])
    assert m.rd and m.mobility != 1.0
    assert full > 0  # decisions that ran all L_S passes (the slow tail) were compared


@needs_numba
def test_the_compiled_passes_from_a_start_without_the_open_shot_and_two_sided() -> None:
    m = _model()
    rng = np.random.default_rng(4)
    zs = _states(m, rng, 20)
    assert _compare(m, zs, 1, start=int(np.flatnonzero(m._extendable)[0])) > 0
    assert _compare(m, zs[:3], 2, start=int(np.flatnonzero(m.is_target)[0])) == 0
    m._open = False
    assert _compare(m, zs, 3) > 0
    two = _model(ShapingParams(one_sided=False))
    assert not two._sampler.has_os
    assert _compare(two, _states(two, np.random.default_rng(6), 20), 4) > 0
    seven = _model(ShapingParams(n_s=7, l_s=4))
    assert _compare(seven, _states(seven, np.random.default_rng(7), 20), 5) > 0


@needs_numba
def test_kernel_agrees_can_say_no() -> None:
    """One sequence: numpy's product is a matrix-vector one (another BLAS kernel), whose
    rounding the compiled FMA chain does not reproduce, and the check sees it."""
    m = _model()
    s = m._sampler
    assert compiled.kernel_agrees(s.w_t, m._seg_weight, m._resp_pad, m.params.n_s)
    assert not compiled.kernel_agrees(s.w_t, m._seg_weight, m._resp_pad, 1)
    # A product of four segments is not numpy's left-to-right sum either.
    w4 = np.random.default_rng(0).random((len(m.dt), 4))
    pad4 = np.random.default_rng(1).standard_normal((len(m.dt), 4, 3))
    assert not compiled.kernel_agrees(s.w_t, w4, pad4, m.params.n_s)


@needs_numba
def test_the_compiled_products_by_hand() -> None:
    """The FMA chain rounds once per step: (1 + 2^-30)(1 - 2^-30) = 1 - 2^-60 is
    kept inside the chain; the left-to-right sum of products rounds each product."""
    e = 2.0**-30
    a = np.array([[1.0 + e, 1.0, 0, 0, 0, 0]])
    b = np.array([[1.0 - e], [-1.0], [0], [0], [0], [0]])
    # (1+e)(1-e) rounds to 1 as a product; fma(1, -1, that) = 0. The chain starts with
    # a rounded product, then fuses: 1 * -1 + round((1+e)(1-e)) = 0 exactly.
    assert compiled.gemm_fma(a, b)[0, 0] == 0.0
    a2 = np.array([[1.0, 1.0 + e, 0, 0, 0, 0]])
    b2 = np.array([[-1.0], [1.0 - e], [0], [0], [0], [0]])
    assert compiled.gemm_fma(a2, b2)[0, 0] == -(2.0**-60)  # fused: no rounding of the product
    w = np.array([[1.0, 1.0 + e]])
    r = np.array([[[-1.0, 0.0, 0.0], [1.0 - e, 0.0, 0.0]]])
    assert compiled.vecmat(w, r)[0, 0] == 0.0  # the product rounded to 1 first


@needs_numba
def test_a_model_with_compiled_passes_pickles_and_copies() -> None:
    """The ctypes pointer is not pickled; the copy runs the compiled passes again."""
    m = _model()
    zs = _states(m, np.random.default_rng(8), 10)
    for other in (pickle.loads(pickle.dumps(m)), copy.deepcopy(m)):
        assert other._sampler.m is other and not other._sampler.compiled
        for i, z in enumerate(zs):
            assert other.sample(z, np.random.default_rng(i)) == m.sample(
                z, np.random.default_rng(i)
            )
        assert other._sampler.compiled  # checked again at its first decision


@needs_numba
def test_the_numpy_passes_decide_until_the_compiled_ones_are_loaded(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """While ``kernel`` says it is loading, a model decides with the numpy passes; the first
    decision after the load switches to the compiled ones (the same sequences)."""
    m = _model()
    loading = ShapingModel(load_default())
    monkeypatch.setattr(sampling, "kernel", lambda wait=0.0: None)
    loading._sampler._checked = False
    loading._sampler.compiled = False
    zs = _states(m, np.random.default_rng(9), 8)
    for i, z in enumerate(zs[:4]):
        assert loading.sample(z, np.random.default_rng(i)) == m.sample(z, np.random.default_rng(i))
    assert not loading._sampler.compiled and not loading._sampler._checked
    monkeypatch.undo()
    for i, z in enumerate(zs[4:]):
        assert loading.sample(z, np.random.default_rng(i)) == m.sample(z, np.random.default_rng(i))
    assert loading._sampler.compiled


@needs_numba
def test_the_warm_up_compiles_the_signature_the_sampler_calls() -> None:
    """``compiled.warm`` runs before any decision; a real decision adds no second
    compiled version of ``run_passes`` (its inputs have the warm-up's types)."""
    m = _model()
    z = np.array([r.mean for r in m.templates.regions])[int(np.flatnonzero(m._extendable)[0])]
    m.dive_belief = 0.5
    m.sample(z, np.random.default_rng(0))
    assert len(compiled.run_passes.signatures) == 1
