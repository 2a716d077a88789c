"""Algorithm 1's passes in fewer numpy calls: ``PassSampler`` (issue 21's latency target).

``ShapingModel.sample`` hands its work here when the model allows it
(``PassSampler.supports``). The sequences are the plain sampler's, bit for bit
(tests/bis/test_fast_paths.py): every number is computed by the same IEEE
operations in the same order; only how many numpy calls compute them changes.
A decision costs about 10 passes of some 80 small-array calls each, so the
call count, not the arithmetic, is its time. What is fused:

- one table row per tactic read by one fancy index a pass: the target striker
  pose, eq. 4's striker share and the shot test's terms (rebuilt when the
  keeper's believed reach gain changes);
- eq. 4's one-sided correction: the y' columns of the product doubled in the
  weights (a power of 2 scales every rounding exactly) and the correction added
  only where the keeper is beyond a floor (``where=``, instead of a delta
  multiplied by the mask: there it is an exact 0);
- the shot test: both sides of the keeper in one (2, n) array, the shot's
  tactics' lined-up mask folded into the bounds (a tactic not lined up has
  bounds -inf and +inf, so its probability is 0 or NaN, never >= p_goal);
- the sequences built once from the stacked passes, not pass by pass.

Where numba is installed, every pass runs in one compiled call instead
(``agents.bis.compiled.run_passes``: the same numbers; ``compiled`` says
whether this sampler uses it).
"""

from __future__ import annotations

import importlib.util
import math
import os
import threading
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.special import ndtr

if TYPE_CHECKING:
    from agents.bis.shaping import ShapingModel, Step

_PI = math.pi
_TWO_PI = 2.0 * math.pi

# The compiled passes' module, loaded once per process in a background thread
# (importing numba and scipy's cython_special and reading numba's cache take
# 1-2 s, a first compile 5-12 s: a decision must not wait for that, e.g. a
# lockstep seat's 1 s deadline). The sequences are the same either way.
_kernel_module: Any = None
_kernel_ready = threading.Event()
_kernel_lock = threading.Lock()
_kernel_thread: threading.Thread | None = None
kernel_failure: str | None = None  # why the compiled passes could not be loaded, if they could not


def kernel_wanted() -> bool:
    """numba importable and ``ARENA_BIS_KERNEL`` not ``python`` (without importing it)."""
    if os.environ.get("ARENA_BIS_KERNEL", "") == "python":
        return False
    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):  # an import hook that refuses it, a broken install
        return False


def _load_kernel() -> None:
    global _kernel_module, kernel_failure
    try:
        from agents.bis import compiled

        if compiled.enabled() and compiled.NDTR is not None:
            compiled.warm()
            _kernel_module = compiled
    except Exception as e:  # a broken numba install: the numpy passes, and why
        kernel_failure = f"{type(e).__name__}: {e}"
        _kernel_module = None
    finally:
        _kernel_ready.set()


def kernel(wait: float | None = 0.0) -> Any:
    """agents.bis.compiled once loaded, None while it loads, False when it cannot be.

    The first call starts the load in a thread of its own (not a daemon: a process
    does not exit in the middle of a compile). ``wait``: seconds to wait for it
    (None: until it is loaded). A process forked while it loads (a pool worker)
    has no loading thread: it keeps the numpy passes.
    """
    global _kernel_thread
    if os.environ.get("ARENA_BIS_KERNEL", "") == "python":
        return False
    if not _kernel_ready.is_set():
        with _kernel_lock:
            if _kernel_thread is None:
                if not kernel_wanted():
                    return False
                _kernel_thread = threading.Thread(
                    target=_load_kernel, name="bis-compiled-passes", daemon=False
                )
                _kernel_thread.start()
        if wait is None or wait > 0:
            _kernel_ready.wait(wait)
        if not _kernel_ready.is_set():
            return None
    return _kernel_module if _kernel_module is not None else False


class PassSampler:
    """Algorithm 1 with equation 6 for one ``ShapingModel`` (see the module docstring)."""

    def __init__(self, model: ShapingModel, step: type[Step]) -> None:
        self.m = model
        self.step = step
        g = model.gauss
        r = model.n_regions
        self.r = r
        os_at = g._os_at
        self.supports = bool(
            g.split and model.params.n_s >= 2 and (len(g._os) == 0 or isinstance(os_at, slice))
        )
        self.has_os = len(g._os) > 0
        # Eq. 4's keeper part, region-major (W^T @ z^T: the same numbers as z @ W, with
        # each component's block of regions a contiguous block of rows): components 3-5
        # of every region, then the one-sided regions' y' terms, those doubled
        # (``RegionGaussians._one_sided`` doubles them; a power of 2 is exact).
        w = g._w_keeper.copy()
        b = g._b_keeper.copy()
        w[:, 3 * r :] *= 2.0
        b[3 * r :] *= 2.0
        self.w_t = np.ascontiguousarray(w.T)
        self.b_col = b[:, None].copy()
        self.os_at = os_at
        self.os_side = g._os_side[:, None].copy()
        self.os_floor_eps = g._os_floor_eps[:, None].copy()
        self.os_mu = g._os_mu[:, None].copy()
        self.os_ww = g._os_ww[:, None].copy()
        self.log_norm = g.log_norm[:, None].copy()
        self.no_tactics = model._no_tactics_penalty[:, None].copy()
        self.target_only = model._target_only[:, None].copy()
        # The one-sided check of a pass: side and floor of each region (2, R).
        self.side_floor = np.vstack([g.side, g.floor_eps])
        # Per tactic (columns): its target striker pose and eq. 4's striker share.
        self.striker = np.ascontiguousarray(np.hstack([model._target_striker, model._tactic_sq]).T)
        shot = model.shot
        self.reach2 = np.array([[shot.reach], [-shot.reach]])
        body = shot.reach - shot.dive_reach
        self.reach4 = np.array([[shot.reach], [-shot.reach], [body], [-body]])
        self.sign2 = np.array([[-1.0], [1.0]])
        self.sign4 = np.array([[-1.0], [1.0], [-1.0], [1.0]])
        self._gain = math.nan
        self._shot = np.zeros((10, 0))
        # The compiled passes (agents/bis/compiled.py): loaded in the background
        # (``kernel``); the first decision after that checks that its products equal
        # numpy's here (``_try_compiled``), and the numpy passes serve until then.
        self.compiled = False
        self._checked = not self.supports or kernel() is False
        self._b = np.ascontiguousarray(b)

    def _try_compiled(self, wait: float | None = 0.0) -> None:
        """Use the compiled passes if loaded (waiting up to ``wait`` s; None: until it is)."""
        k = kernel(wait)
        if k is None:
            return  # still loading: the numpy passes this time
        self._checked = True
        if k is False:
            return
        m, g = self.m, self.m.gauss
        if not k.kernel_agrees(self.w_t, m._seg_weight, m._resp_pad, m.params.n_s):
            return
        self._run = k.run_passes
        self._ndtr = k.NDTR
        self._chain = k.striker_chain(self.w_t, self.striker)
        os_at = self.os_at
        self._os_lo = int(os_at.start) if isinstance(os_at, slice) else 0
        self._os_flat = [
            np.ascontiguousarray(a, dtype=float)
            for a in (g._os_side, g._os_floor_eps, g._os_mu, g._os_ww)
        ]
        self._side = np.ascontiguousarray(g.side, dtype=float)
        self._floor_eps = np.ascontiguousarray(g.floor_eps, dtype=float)
        flat = (self.log_norm, self.no_tactics, self.target_only)
        self._flat = [np.ascontiguousarray(a[:, 0]) for a in flat]
        self.compiled = True

    def wait_compiled(self, timeout: float | None = None) -> bool:
        """Wait for the compiled passes (benchmarks, tests); whether this sampler uses them."""
        if not self._checked:
            self._try_compiled(timeout)
        return self.compiled

    def __getstate__(self) -> dict[str, Any]:
        """Picklable (a model is copied and sent to workers): without the ctypes pointer;
        the copy checks the compiled passes again at its first decision."""
        state = self.__dict__.copy()
        for key in ("_run", "_ndtr"):
            state.pop(key, None)
        state["compiled"] = False
        state["_checked"] = not self.supports
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if not self._checked and kernel() is False:
            self._checked = True

    def _shot_table(self) -> np.ndarray:
        """(10, tactics): y_s, sd_e, w, -w, w, -w, top, bottom, top, bottom of each tactic.

        w is the keeper's walk at the current reach gain; a tactic not lined up
        has top -inf and bottom +inf (its probability is then 0 or NaN).
        """
        m = self.m
        gain = m.reach_gain
        if gain != self._gain:
            self._gain = gain
            c = m._pass_shot_terms()  # y_s, sd_e, top, bottom, walk
            lined = m._shot_tactics
            top = np.where(lined, c[:, 2], -np.inf)
            bottom = np.where(lined, c[:, 3], np.inf)
            w = c[:, 4]
            self._shot = np.vstack([c[:, 0], c[:, 1], w, -w, w, -w, top, bottom, top, bottom])
        return self._shot

    def sample(self, z: np.ndarray, rng: np.random.Generator, first: int) -> list[tuple[Any, ...]]:
        """``ShapingModel.sample`` from region ``first`` (its draws, in its order)."""
        m = self.m
        p = m.params
        n = p.n_s
        u_t = rng.random((p.l_s, n))
        u_resp = rng.random((p.l_s, n, m._max_segments))
        if not m._extendable[first]:
            return [() for _ in range(n)]
        if not self._checked:
            self._try_compiled()
        if self.compiled:
            return self._sample_compiled(z, first, u_t, u_resp)
        u_tactic = u_t[:, :, None]
        rho = np.full(n, first, dtype=np.int64)
        keeper = np.empty((n, 3))
        keeper[:] = np.asarray(z, dtype=float)[3:]
        shot_tab = self._shot_table()
        striker_tab = self.striker
        r = self.r
        k_ = 4 if m.dive_belief < 1.0 else 2
        reach = self.reach4 if k_ == 4 else self.reach2
        sign = self.sign4 if k_ == 4 else self.sign2
        dive = m.dive_belief
        p_goal = p.shot.p_goal
        one_sided = p.one_sided
        is_target = m.is_target
        extendable = m._extendable
        cdf, ids = m._tactic_cdf, m._tactic_ids
        resp_count, resp_pad, seg_weight = m._resp_count, m._resp_pad, m._seg_weight
        all_responded = m._all_responded
        is_open = m._open
        w_t, b_col = self.w_t, self.b_col
        active = np.ones(n, dtype=bool)
        taus: list[np.ndarray] = []
        prevs: list[np.ndarray] = []
        nxts: list[np.ndarray] = []
        stays: list[np.ndarray] = []  # after each pass but the last: still extended
        for j in range(p.l_s):
            # Equation 5 (inverse CDF) and equation 6, as ``ShapingModel.sample``.
            k = np.add.reduce(cdf.take(rho, axis=0) < u_tactic[j], axis=1)
            tau = ids[rho, k]
            counts = resp_count.take(tau)[:, None]
            picks = (u_resp[j] * counts).astype(np.int64)
            if not all_responded:
                picks = np.minimum(picks, counts - 1)
            resp = resp_pad[tau[:, None], picks]
            keeper = keeper + (seg_weight.take(tau, axis=0)[:, None, :] @ resp)[:, 0, :]
            heading = keeper[:, 2]  # wrapped to [-pi, pi) in place: the same three operations
            np.add(heading, _PI, out=heading)
            np.remainder(heading, _TWO_PI, out=heading)
            np.subtract(heading, _PI, out=heading)
            st = striker_tab.take(tau, axis=1)
            states = np.concatenate((st[:3], keeper.T))  # (6, n)
            # Equation 4 given the striker share (``RegionGaussians.log_pdf_given``).
            out = w_t @ states
            np.subtract(out, b_col, out=out)
            sq = out[: 3 * r]
            np.square(sq, out=sq)
            q = st[3:] + out[:r]
            np.add(q, out[r : 2 * r], out=q)
            np.add(q, out[2 * r : 3 * r], out=q)
            y = states[4]
            if self.has_os:
                beyond = self.os_side * y >= self.os_floor_eps
                if np.count_nonzero(beyond):
                    extra = out[3 * r :]  # the one-sided y' terms (doubled), unsquared
                    delta = self.os_mu - y
                    delta *= beyond
                    extra += delta * self.os_ww
                    extra *= delta
                    q[self.os_at] += extra
            q *= -0.5
            q += self.log_norm
            nxt = q.argmax(axis=0)
            tn = is_target.take(nxt)
            if one_sided and np.count_nonzero(tn):
                sf = self.side_floor.take(nxt, axis=1)
                bad = sf[0] * y < sf[1]
                bad &= tn
                if np.count_nonzero(bad):
                    nxt[bad] = (q.take(bad.nonzero()[0], axis=1) + self.no_tactics).argmax(axis=0)
                    tn = is_target.take(nxt)
            if is_open:
                # ``ShapingModel._locate_pass``'s shot test: the keeper at y +- walk.
                c = shot_tab.take(tau, axis=1)
                e = y + c[2 : 2 + k_]
                e += reach
                e -= c[0]
                e /= c[1]
                d = ndtr(e)
                d -= c[6 : 6 + k_]
                d *= sign  # top - phi as -(phi - top): the same number
                np.maximum(d, 0.0, out=d)
                pr = d[0] + d[1]
                if k_ == 4:
                    pr = dive * pr + (1.0 - dive) * (d[2] + d[3])
                hit = ((pr >= p_goal) > tn).nonzero()[0]
                if len(hit):
                    nxt[hit] = (q.take(hit, axis=1) + self.target_only).argmax(axis=0)
            taus.append(tau)
            prevs.append(rho)
            nxts.append(nxt)
            rho = nxt
            active = active & extendable.take(nxt)
            if not np.count_nonzero(active) or j == p.l_s - 1:
                break
            stays.append(active)
        return self._sequences(taus, prevs, nxts, stays, n)

    def _sample_compiled(
        self, z: np.ndarray, first: int, u_t: np.ndarray, u_resp: np.ndarray
    ) -> list[tuple[Any, ...]]:
        """``sample``'s passes in one call of ``compiled.run_passes`` (the same sequences)."""
        m = self.m
        l_s, n = u_t.shape
        taus = np.empty((l_s, n), dtype=np.int64)
        prevs = np.empty((l_s, n), dtype=np.int64)
        nxts = np.empty((l_s, n), dtype=np.int64)
        lens = np.empty(n, dtype=np.int64)
        k_ = 4 if m.dive_belief < 1.0 else 2
        reach = (self.reach4 if k_ == 4 else self.reach2)[:, 0].copy()
        sign = (self.sign4 if k_ == 4 else self.sign2)[:, 0].copy()
        os_side, os_floor_eps, os_mu, os_ww = self._os_flat
        log_norm, no_tactics, target_only = self._flat
        keeper0 = np.ascontiguousarray(np.asarray(z, dtype=float)[3:6])
        self._run(
            self._ndtr, int(first), keeper0, u_t, u_resp,
            m._tactic_cdf, m._tactic_ids, m._resp_count, m._resp_pad, m._seg_weight,
            bool(m._all_responded), self.striker, self._chain, self.w_t, self._b, 3 * self.r,
            self._os_lo, os_side, os_floor_eps, os_mu, os_ww,
            log_norm, no_tactics, target_only, self._side, self._floor_eps,
            m.is_target, m._extendable, self._shot_table(), k_, reach, sign,
            float(m.dive_belief), float(m.params.shot.p_goal), bool(m.params.one_sided),
            bool(m._open), bool(self.has_os), taus, prevs, nxts, lens,
        )  # fmt: skip
        done = int(lens.max())
        t_l = taus[:done].T.tolist()
        a_l = prevs[:done].T.tolist()
        b_l = nxts[:done].T.tolist()
        make = partial(tuple.__new__, self.step)
        return [
            tuple(map(make, zip(t_l[i][:k], a_l[i][:k], b_l[i][:k], strict=True)))
            for i, k in enumerate(lens.tolist())
        ]

    def _sequences(
        self,
        taus: list[np.ndarray],
        prevs: list[np.ndarray],
        nxts: list[np.ndarray],
        stays: list[np.ndarray],
        n: int,
    ) -> list[tuple[Any, ...]]:
        """The Step tuples: sequence i holds the passes up to the one it stopped after."""
        t_l = np.array(taus).T.tolist()
        a_l = np.array(prevs).T.tolist()
        b_l = np.array(nxts).T.tolist()
        # A sequence stops after the first pass that leaves it unextendable (the
        # active mask only falls), so its length is 1 + the passes it stayed active in.
        lens = (np.add.reduce(np.array(stays), axis=0) + 1).tolist() if stays else [1] * n
        make = partial(tuple.__new__, self.step)  # Step(t, a, b) without its Python __new__
        return [
            tuple(map(make, zip(t_l[i][:k], a_l[i][:k], b_l[i][:k], strict=True)))
            for i, k in enumerate(lens)
        ]
