"""The regions' normal distributions of equation 4, precomputed: ``RegionGaussians``.

Pure numpy. ``agents.bis.shaping.ShapingModel`` builds one over every region of the
templates (the shaping regions and the final-state clusters) and asks it for
``log_pdf`` (equation 4's densities, vectorised over leading axes) and ``argmax``
(the current region). The one-sided target regions of issue 13 are here too: for
those regions a keeper further out than the demonstrators' counts as at the region's
mean in y' (docs/bis.md).
"""

from __future__ import annotations

import math

import numpy as np

_LOG_2PI = math.log(2.0 * math.pi)


class RegionGaussians:
    """The regions' normal distributions, precomputed for equation 4.

    ``one_sided`` (a mask over regions) and ``keeper_floor``: for those regions
    the keeper's lateral offset y' counts as at the region's mean whenever the
    keeper is on the region's side and at least ``keeper_floor`` out (a keeper
    further out than the demonstrators' is in the target region, not out of it).
    """

    def __init__(
        self,
        means: np.ndarray,
        covs: np.ndarray,
        one_sided: np.ndarray | None = None,
        keeper_floor: np.ndarray | None = None,
    ) -> None:
        self.means = np.asarray(means, dtype=float)
        chol = np.linalg.cholesky(np.asarray(covs, dtype=float))
        # ||L^-1 (z - mu)||^2 is the Mahalanobis distance; log|Sigma| = 2 sum log diag L.
        eye = np.broadcast_to(np.eye(self.means.shape[1]), chol.shape)
        self.whiten = np.linalg.solve(chol, eye)
        self.log_norm = -0.5 * (
            2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
            + self.means.shape[1] * _LOG_2PI
        )

        # All regions' whitening stacked into one matrix: one BLAS product per batch.
        # Its columns are component-major (component i of every region, then i + 1),
        # so that the squared components of all regions are contiguous blocks.
        r, k = self.means.shape
        self._w_flat = self.whiten.transpose(1, 0, 2).reshape(r * k, k)
        self._w_mu = np.einsum("rij,rj->ir", self.whiten, self.means).reshape(r * k)
        self.one_sided = (
            np.zeros(r, dtype=bool) if one_sided is None else np.asarray(one_sided, dtype=bool)
        )
        self.side = np.where(self.means[:, 4] < 0.0, -1.0, 1.0)
        self.keeper_floor = (
            np.abs(self.means[:, 4]) if keeper_floor is None else np.asarray(keeper_floor, float)
        )
        # For the one-sided regions only: how y' enters each whitened state, so
        # that ||y + delta w||^2 = ||y||^2 + 2 delta y.w + delta^2 w.w costs a dot.
        self._os = np.flatnonzero(self.one_sided)
        w_os = self.whiten[self._os, :, 4]
        self._os_ww = np.square(w_os).sum(axis=1)
        # y_t . w_t = z . (W_t^T w_t) - (W_t mu_t) . w_t: extra columns of the one product.
        os_a = np.einsum("tij,ti->tj", self.whiten[self._os], w_os)
        os_c = np.einsum("tij,tj,ti->t", self.whiten[self._os], self.means[self._os], w_os)
        self._w_all = np.vstack([self._w_flat, os_a]).T.copy()
        self._b_all = np.concatenate([self._w_mu, os_c])
        self._rk = r * k
        # The target regions are the last clusters: usually a contiguous block (a view).
        lo = int(self._os[0]) if len(self._os) else 0
        contiguous = np.array_equal(self._os, np.arange(lo, lo + len(self._os)))
        self._os_at: slice | np.ndarray = slice(lo, lo + len(self._os)) if contiguous else self._os
        self._os_mu = self.means[self._os, 4]
        self._os_side = self.side[self._os]
        self._os_floor = self.keeper_floor[self._os]
        # The comparison thresholds of ``beyond``, computed once (the same values).
        self.floor_eps = self.keeper_floor - 1e-12
        self._os_floor_eps = self._os_floor - 1e-12
        # The whitening is lower triangular (L^-1), so the first three whitened
        # components depend on the striker part alone: ``striker_sq`` precomputes
        # their squares' sum for fixed striker poses and ``log_pdf_given`` adds the
        # keeper's three (the columns from 3R on), the same numbers in the same order.
        self.split = k == 6 and not np.triu(self.whiten, 1).any()
        self._w_keeper = self._w_all[:, 3 * r :].copy()
        self._b_keeper = self._b_all[3 * r :].copy()

    def beyond(self, y_keeper: np.ndarray | float) -> np.ndarray:
        """(..., R): the keeper on region r's side and at least its floor out (any region)."""
        yk = np.asarray(y_keeper, dtype=float)[..., None]
        return self.side * yk >= self.floor_eps

    def log_pdf(self, z: np.ndarray) -> np.ndarray:
        """log N(z | mu_r, Sigma_r) for (..., 6) states: shape (..., R).

        For the ``one_sided`` regions, y' is taken as the region's mean where
        ``beyond`` holds (see the class docstring).
        """
        z = np.asarray(z, dtype=float)
        r, k = self.means.shape
        rk = self._rk
        out = z @ self._w_all
        np.subtract(out, self._b_all, out=out)
        # Squared whitened components summed left to right, k = 0..5: the order of
        # numpy's reduction over a short axis, in a few in-place calls on
        # contiguous (..., R) blocks instead of one reduction that costs more per
        # element than the sum.
        sq = out[..., :rk]
        np.square(sq, out=sq)
        q = sq[..., :r] + sq[..., r : 2 * r]
        for i in range(2, k):
            np.add(q, sq[..., i * r : (i + 1) * r], out=q)
        if len(self._os):
            self._one_sided(q, z, out[..., rk:])
        q *= -0.5
        q += self.log_norm
        return q

    def striker_sq(self, striker: np.ndarray) -> np.ndarray:
        """(n, R): the summed squares of the whitened components 0-2 for striker poses.

        Computed as ``log_pdf`` computes them (a keeper of 0 changes nothing:
        its coefficients there are exact zeros); at least two rows per product,
        as the matrix-matrix product and the matrix-vector one round differently.
        """
        st = np.atleast_2d(np.asarray(striker, dtype=float))
        n, r = len(st), self.means.shape[0]
        z = np.zeros((max(n, 2), 6))
        z[:n, :3] = st
        out = z @ self._w_all - self._b_all
        sq = np.square(out[:n, : 3 * r])
        q = sq[:, :r] + sq[:, r : 2 * r]
        q += sq[:, 2 * r : 3 * r]
        return q

    def log_pdf_given(self, z: np.ndarray, s_sq: np.ndarray) -> np.ndarray:
        """``log_pdf`` of (n, 6) states, n >= 2, given ``striker_sq`` of their striker parts."""
        r = self.means.shape[0]
        out = z @ self._w_keeper
        np.subtract(out, self._b_keeper, out=out)
        extra = out[:, 3 * r :].copy()  # the one-sided regions' y' terms, unsquared
        np.square(out, out=out)  # (contiguous: faster than the strided squares alone)
        q = s_sq + out[:, :r]
        np.add(q, out[:, r : 2 * r], out=q)
        np.add(q, out[:, 2 * r : 3 * r], out=q)
        if len(self._os):
            self._one_sided(q, z, extra)
        q *= -0.5
        q += self.log_norm
        return q

    def _one_sided(self, q: np.ndarray, z: np.ndarray, extra: np.ndarray) -> None:
        """Add the one-sided target regions' y' correction to q in place (``log_pdf``)."""
        yk = z[..., 4:5]
        beyond = self._os_side * yk >= self._os_floor_eps
        if not np.count_nonzero(beyond):
            return  # every correction is an exact 0
        delta = self._os_mu - yk
        delta *= beyond
        extra *= 2.0
        extra += delta * self._os_ww
        extra *= delta
        q[..., self._os_at] += extra

    def mahalanobis2(self, z: np.ndarray, r: int) -> float:
        """Squared Mahalanobis distance of one state from region r."""
        y = self.whiten[r] @ (np.asarray(z, dtype=float) - self.means[r])
        return float(y @ y)

    def argmax(self, z: np.ndarray) -> np.ndarray | int:
        """Equation 4 (vectorised over leading axes)."""
        best = np.argmax(self.log_pdf(z), axis=-1)
        return int(best) if np.ndim(best) == 0 else best
