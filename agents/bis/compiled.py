"""Algorithm 1's passes as one compiled call (numba), bit for bit ``PassSampler``'s.

Issue 21's latency target: a decision of ``PassSampler.sample`` is some 10
passes of ~80 small numpy calls, and the calls, not the arithmetic, are its
time. ``run_passes`` runs every pass of every sequence in one call of
``@njit(cache=True)`` code, without fastmath (no reassociation, no FMA
contraction): each number is the one numpy computes, by the same IEEE
operations in the same order:

- equation 5's inverse-CDF count, equation 6's ``(u * count).astype(int64)``
  picks and the (1, S) @ (S, 3) response product (numpy's own loop for these
  shapes: w0 r0 + w1 r1, left to right, no FMA);
- the heading wrap: numpy's ``remainder`` (fmod, plus the divisor when the
  result's sign differs; +0 for an exact 0);
- equation 4's whitening product ``w_t @ states``: OpenBLAS's dgemm, which on
  this build (Haswell kernel, k = 6) is a left-to-right chain of fused
  multiply-adds; the kernel calls ``llvm.fma`` in that order;
- the shot test's normal CDF: scipy's own ``ndtr`` (cython_special's C
  function, passed in as a function pointer: the same code as the ufunc).

What depends on the machine (the BLAS kernel, the product of more than two
segments) is checked, not assumed: ``kernel_agrees`` compares the compiled
products with numpy's on the model's own matrices, and ``PassSampler`` uses the
compiled passes only when it agrees (else, and when numba is missing or
``ARENA_BIS_KERNEL=python``, the numpy passes). tests/bis/test_compiled.py
compares whole decisions, sequences and generator state, with the numpy path.
``agents.bis.sampling.kernel`` imports this module and runs ``warm`` in a
background thread, so that no decision waits for numba.

The passes are not batched over a leading axis of passes: pass j + 1 draws its
tactic from the region that pass j's argmax chose and moves the keeper that
pass j moved, so a pass cannot start before the previous one ends. Rows
(sequences) are independent, so each row runs its passes until it stops; the
numpy passes run every row in every pass and drop what follows a row's stop.
"""

from __future__ import annotations

import ctypes
import math
import os
from typing import Any

import numpy as np
from scipy.special import ndtr

try:  # numba is optional: without it the numpy passes run (the same sequences)
    from llvmlite import ir
    from numba import njit, types
    from numba.core import cgutils
    from numba.extending import get_cython_function_address, intrinsic

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised where numba is not installed
    HAVE_NUMBA = False

_PI = math.pi
_TWO_PI = 2.0 * math.pi


def enabled() -> bool:
    """Whether the compiled passes may run: numba importable and not switched off."""
    return HAVE_NUMBA and os.environ.get("ARENA_BIS_KERNEL", "") != "python"


if HAVE_NUMBA:

    def _fma_typer(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
        """a * b + c rounded once (LLVM's llvm.fma.f64, as the BLAS kernel's vfmadd)."""
        sig = types.float64(types.float64, types.float64, types.float64)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            fnty = ir.FunctionType(ir.DoubleType(), [ir.DoubleType()] * 3)
            fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.fma.f64")
            return builder.call(fn, args)

        return sig, codegen

    _fma: Any = intrinsic(_fma_typer)

    try:  # scipy's ndtr for a double (a fused name: kernel_agrees checks it is ndtr)
        _ndtr_addr = get_cython_function_address("scipy.special.cython_special", "__pyx_fuse_1ndtr")
        NDTR: Any = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_double)(_ndtr_addr)
    except (ValueError, ImportError):  # pragma: no cover - another scipy's names
        NDTR = None

    @njit(cache=True)
    def ndtr_many(fn: Any, x: np.ndarray) -> np.ndarray:
        """``fn`` (the compiled passes' ndtr) of every element, called as the passes call it."""
        out = np.empty_like(x)
        for i in range(x.shape[0]):
            out[i] = fn(x[i])
        return out

    @njit(cache=True)
    def _argmax_add(q: np.ndarray, add: np.ndarray) -> int:
        """numpy's argmax of q + add: the first NaN, else the first maximum."""
        best = 0
        bv = q[0] + add[0]
        if bv != bv:
            return 0
        for r in range(1, q.shape[0]):
            v = q[r] + add[r]
            if v != v:
                return r
            if v > bv:
                bv = v
                best = r
        return best

    @njit(cache=True)
    def _argmax(q: np.ndarray) -> int:
        best = 0
        bv = q[0]
        if bv != bv:
            return 0
        for r in range(1, q.shape[0]):
            v = q[r]
            if v != v:
                return r
            if v > bv:
                bv = v
                best = r
        return best

    @njit(cache=True)
    def gemm_fma(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """a @ b as the kernel computes it (a left-to-right FMA chain over k)."""
        m, k = a.shape
        n = b.shape[1]
        out = np.empty((m, n))
        for i in range(m):
            for j in range(n):
                acc = a[i, 0] * b[0, j]
                for c in range(1, k):
                    acc = _fma(a[i, c], b[c, j], acc)
                out[i, j] = acc
        return out

    @njit(cache=True)
    def striker_chain(w_t: np.ndarray, striker: np.ndarray) -> np.ndarray:
        """(tactics, K): the first three steps of ``gemm_fma``'s chain per tactic target pose.

        In Algorithm 1 the striker part of a state is its tactic's target pose,
        so the chain's first three steps (w0 s0, then two FMAs) are the same
        numbers in every pass: computed once, the pass continues from them.
        """
        n_t = striker.shape[1]
        k_n = w_t.shape[0]
        out = np.empty((n_t, k_n))
        for t in range(n_t):
            for c in range(k_n):
                acc = w_t[c, 0] * striker[0, t]
                acc = _fma(w_t[c, 1], striker[1, t], acc)
                out[t, c] = _fma(w_t[c, 2], striker[2, t], acc)
        return out

    @njit(cache=True)
    def vecmat(w: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Row t: w[t] (S,) @ r[t] (S, 3) as the kernel computes it (left to right)."""
        n_t, n_s, n_d = r.shape
        out = np.empty((n_t, n_d))
        for t in range(n_t):
            for d in range(n_d):
                acc = w[t, 0] * r[t, 0, d]
                for g in range(1, n_s):
                    acc = acc + w[t, g] * r[t, g, d]
                out[t, d] = acc
        return out

    @njit(cache=True)
    def run_passes(
        ndtr: Any,
        first: int,
        keeper0: np.ndarray,
        u_tactic: np.ndarray,
        u_resp: np.ndarray,
        cdf: np.ndarray,
        ids: np.ndarray,
        resp_count: np.ndarray,
        resp_pad: np.ndarray,
        seg_weight: np.ndarray,
        all_responded: bool,
        striker: np.ndarray,
        chain: np.ndarray,
        w_t: np.ndarray,
        b: np.ndarray,
        n_sq: int,
        os_lo: int,
        os_side: np.ndarray,
        os_floor_eps: np.ndarray,
        os_mu: np.ndarray,
        os_ww: np.ndarray,
        log_norm: np.ndarray,
        no_tactics: np.ndarray,
        target_only: np.ndarray,
        side: np.ndarray,
        floor_eps: np.ndarray,
        is_target: np.ndarray,
        extendable: np.ndarray,
        shot: np.ndarray,
        k_: int,
        reach: np.ndarray,
        sign: np.ndarray,
        dive: float,
        p_goal: float,
        one_sided: bool,
        is_open: bool,
        has_os: bool,
        taus: np.ndarray,
        prevs: np.ndarray,
        nxts: np.ndarray,
        lens: np.ndarray,
    ) -> None:
        """Every pass of every sequence (see the module docstring); fills taus, prevs,
        nxts (passes, sequences) and lens (each sequence's length)."""
        n_pass, n = u_tactic.shape
        n_seg = u_resp.shape[2]
        width = cdf.shape[1]
        r_n = log_norm.shape[0]
        k_n = w_t.shape[0]
        n_os = os_mu.shape[0]
        b_pad = resp_pad.shape[1]
        out = np.empty(k_n)
        q = np.empty(r_n)
        s = np.empty(6)
        resp = np.empty(3)
        picks = np.empty(n_seg, dtype=np.int64)
        for i in range(n):
            kx = keeper0[0]
            ky = keeper0[1]
            kh = keeper0[2]
            rho = first
            lens[i] = n_pass
            for j in range(n_pass):
                # Equation 5: the inverse-CDF draw.
                u = u_tactic[j, i]
                k = 0
                for c in range(width):
                    if cdf[rho, c] < u:
                        k += 1
                tau = ids[rho, k]
                # Equation 6: the picked responses, weighted and summed.
                cnt = resp_count[tau]
                for g in range(n_seg):
                    p = np.int64(u_resp[j, i, g] * np.float64(cnt))
                    if not all_responded and p > cnt - 1:
                        p = cnt - 1
                    if p < 0:
                        p += b_pad  # numpy's index -1
                    picks[g] = p
                for d in range(3):
                    acc = seg_weight[tau, 0] * resp_pad[tau, picks[0], d]
                    for g in range(1, n_seg):
                        acc = acc + seg_weight[tau, g] * resp_pad[tau, picks[g], d]
                    resp[d] = acc
                kx = kx + resp[0]
                ky = ky + resp[1]
                h = kh + resp[2]
                h = h + _PI
                m = np.fmod(h, _TWO_PI)  # numpy's remainder: fmod, then the sign
                if m != 0.0:
                    if m < 0.0:
                        m += _TWO_PI
                else:
                    m = 0.0
                kh = m - _PI
                # Equation 4 given the striker share.
                s[3] = kx
                s[4] = ky
                s[5] = kh
                for c in range(k_n):
                    acc = chain[tau, c]  # the striker's three terms of the chain
                    for e in range(3, 6):
                        acc = _fma(w_t[c, e], s[e], acc)
                    o = acc - b[c]
                    if c < n_sq:
                        o = o * o
                    out[c] = o
                for r in range(r_n):
                    v = striker[3 + r, tau] + out[r]
                    v = v + out[r_n + r]
                    v = v + out[2 * r_n + r]
                    q[r] = v
                y = ky
                if has_os:
                    anyb = False
                    for t in range(n_os):
                        if os_side[t] * y >= os_floor_eps[t]:
                            anyb = True
                    if anyb:
                        for t in range(n_os):
                            on = 1.0 if os_side[t] * y >= os_floor_eps[t] else 0.0
                            delta = (os_mu[t] - y) * on
                            extra = out[n_sq + t] + delta * os_ww[t]
                            extra = extra * delta
                            q[os_lo + t] = q[os_lo + t] + extra
                for r in range(r_n):
                    q[r] = q[r] * -0.5
                    q[r] = q[r] + log_norm[r]
                nxt = _argmax(q)
                tn = is_target[nxt]
                if one_sided and tn and side[nxt] * y < floor_eps[nxt]:
                    nxt = _argmax_add(q, no_tactics)
                    tn = is_target[nxt]
                if is_open:
                    # The shot test: the keeper at y +- walk (``PassSampler.sample``).
                    pr0 = 0.0
                    pr1 = 0.0
                    for a in range(k_):
                        e = y + shot[2 + a, tau]
                        e = e + reach[a]
                        e = e - shot[0, tau]
                        e = e / shot[1, tau]
                        dd = ndtr(e)
                        dd = dd - shot[6 + a, tau]
                        dd = dd * sign[a]
                        if dd < 0.0:  # np.maximum(d, 0): NaN stays NaN
                            dd = 0.0
                        if a == 0:
                            pr0 = dd
                        elif a == 1:
                            pr0 = pr0 + dd
                        elif a == 2:
                            pr1 = dd
                        else:
                            pr1 = pr1 + dd
                    pr = pr0
                    if k_ == 4:
                        pr = dive * pr0 + (1.0 - dive) * pr1
                    if pr >= p_goal and not tn:
                        nxt = _argmax_add(q, target_only)
                taus[j, i] = tau
                prevs[j, i] = rho
                nxts[j, i] = nxt
                rho = nxt
                if not extendable[nxt]:
                    lens[i] = j + 1
                    break


def kernel_agrees(w_t: np.ndarray, seg_weight: np.ndarray, resp_pad: np.ndarray, n_s: int) -> bool:
    """Whether the compiled products equal numpy's on these matrices, bit for bit.

    Equation 4's ``w_t @ states`` (BLAS: the kernel depends on the machine) and
    equation 6's ``(n, 1, S) @ (n, S, 3)`` (numpy's loop), on random states of
    the shape the sampler uses (``n_s`` sequences: one is a matrix-vector
    product, another kernel, which the sampler never runs) and on every
    tactic's responses; and the normal CDF against ``scipy.special.ndtr``.
    """
    if not enabled() or NDTR is None:
        return False
    rng = np.random.default_rng(12345)
    x = np.concatenate([np.linspace(-40.0, 40.0, 4001), rng.standard_normal(2000) * 3.0])
    x = np.concatenate([x, [np.inf, -np.inf, np.nan]])
    if ndtr_many(NDTR, x).tobytes() != ndtr(x).tobytes():
        return False
    for _ in range(4):
        states = np.ascontiguousarray(rng.standard_normal((6, n_s)) * 2.0)
        if not np.array_equal(gemm_fma(w_t, states), w_t @ states):
            return False
    n_t, b_pad, _ = resp_pad.shape
    s = seg_weight.shape[1]
    picks = rng.integers(0, b_pad, size=(n_t, s))
    rows = resp_pad[np.arange(n_t)[:, None], picks]  # (T, S, 3)
    ref = (seg_weight[:, None, :] @ rows)[:, 0, :]
    return bool(np.array_equal(vecmat(seg_weight, np.ascontiguousarray(rows)), ref))


def warm() -> None:
    """Compile (or read from numba's cache) every function here, on small inputs of the
    sampler's types, so that no decision waits for it (``sampling.kernel`` runs this in a
    thread of its own). The inputs are a consistent 2-region, 1-tactic problem."""
    i8 = np.int64
    gemm_fma(np.zeros((2, 6)), np.zeros((6, 2)))
    vecmat(np.zeros((1, 2)), np.zeros((1, 2, 3)))
    ndtr_many(NDTR, np.zeros(2))
    w_t = np.zeros((6, 6))
    striker = np.zeros((5, 1))
    chain = striker_chain(w_t, striker)
    shot = np.ones((10, 1))
    empty = np.zeros(0)
    out = [np.zeros((1, 1), dtype=i8) for _ in range(3)]
    run_passes(
        NDTR, 0, np.zeros(3), np.zeros((1, 1)), np.zeros((1, 1, 1)),
        np.full((2, 1), 2.0), np.zeros((2, 1), dtype=i8), np.ones(1, dtype=i8),
        np.zeros((1, 1, 3)), np.ones((1, 1)), True, striker, chain, w_t, np.zeros(6), 6,
        0, empty, empty.copy(), empty.copy(), empty.copy(),
        np.zeros(2), np.zeros(2), np.zeros(2), np.ones(2), np.zeros(2),
        np.array([False, True]), np.array([True, False]), shot, 2, np.zeros(2), np.ones(2),
        1.0, 0.5, True, True, False, out[0], out[1], out[2], np.zeros(1, dtype=i8),
    )  # fmt: skip
