"""Batched unscented Kalman filter (paper eqs. 3-5, Algorithm 1) for N vehicles at once.

One :meth:`BatchUKF.predict` and one :meth:`BatchUKF.update` call process every tracked
vehicle with numpy array operations, no Python loop over vehicles: means ``x: (N, n)``,
covariances ``P: (N, n, n)``, measurements ``z: (N, m)``.

Numerics follow filterpy's ``UnscentedKalmanFilter`` with ``MerweScaledSigmaPoints``, so
the two agree to rounding (``tests/test_ukf.py`` checks 1e-8 per step):

- sigma points (eq. 3): ``x``, ``x +- rows of U`` with ``U^T U = (n + lambda) P``
  (upper Cholesky factor), ``lambda = alpha^2 (n + kappa) - n``; weights eqs. 3.d-3.f;
- predict: propagate the sigma points, take their weighted mean and covariance, add
  the additive process noise ``Q``; then draw new sigma points from the prior;
- update: pass those through the measurement function, ``S = P_zz + R``,
  ``K = P_xz S^-1``, ``x += K (z - z_hat)``, ``P -= K S K^T``.

Angles are handled by index: an angular state or measurement component is averaged as a
circular mean (atan2 of the weighted sines and cosines) and its residuals are wrapped
to (-pi, pi]. Covariances are symmetrised after every step. If a covariance stops being
positive definite (round-off with very small or very large variances), it is repaired
by clipping its eigenvalues to ``min_eigenvalue`` and the count of repairs is kept in
``repairs``; a covariance with NaN or inf raises :class:`FilterDivergedError` naming the
vehicle rows.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from predictor.tracks import wrap_angle

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Transition = Callable[[FloatArray, float], FloatArray]
Measurement = Callable[[FloatArray], FloatArray]


class FilterDivergedError(FloatingPointError):
    """A covariance or state became NaN/inf; ``rows`` are the vehicles concerned."""

    def __init__(self, rows: Sequence[int], what: str) -> None:
        self.rows = list(rows)
        super().__init__(f"UKF diverged for vehicle row(s) {self.rows}: {what}")


@dataclass(frozen=True)
class MerweSigmaPoints:
    """Van der Merwe's scaled sigma points and weights (eqs. 3.a-3.f).

    Attributes:
        n: State dimension.
        alpha: Spread of the points around the mean (small positive).
        beta: Prior knowledge of the distribution; 2 is optimal for a Gaussian.
        kappa: Secondary scaling, usually 0 or 3 - n.
    """

    n: int
    alpha: float = 1e-3
    beta: float = 2.0
    kappa: float = 0.0

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ValueError(f"state dimension must be >= 1, got {self.n}")
        if not self.alpha > 0:
            raise ValueError(f"alpha must be > 0, got {self.alpha}")
        if self.n + self.lambda_ <= 0:
            raise ValueError(f"n + lambda must be > 0 (alpha={self.alpha}, kappa={self.kappa})")

    @property
    def lambda_(self) -> float:
        """``alpha^2 (n + kappa) - n``."""
        return self.alpha**2 * (self.n + self.kappa) - self.n

    @property
    def num_points(self) -> int:
        """``2 n + 1``."""
        return 2 * self.n + 1

    def weights(self) -> tuple[FloatArray, FloatArray]:
        """Mean weights ``Wm`` and covariance weights ``Wc``, each (2n+1,)."""
        lam, n = self.lambda_, self.n
        wm = np.full(2 * n + 1, 0.5 / (n + lam))
        wc = wm.copy()
        wm[0] = lam / (n + lam)
        wc[0] = lam / (n + lam) + (1.0 - self.alpha**2 + self.beta)
        return wm, wc


def _weighted_mean(sigmas: FloatArray, wm: FloatArray, angles: Sequence[int]) -> FloatArray:
    """Weighted mean over the sigma axis (axis 1) of ``sigmas: (N, S, d)``; circular for angles."""
    mean: FloatArray = np.einsum("s,nsd->nd", wm, sigmas)
    for a in angles:
        s = np.einsum("s,ns->n", wm, np.sin(sigmas[:, :, a]))
        c = np.einsum("s,ns->n", wm, np.cos(sigmas[:, :, a]))
        mean[:, a] = np.arctan2(s, c)
    return mean


def _residual(a: FloatArray, b: FloatArray, angles: Sequence[int]) -> FloatArray:
    d: FloatArray = a - b
    for i in angles:
        d[..., i] = wrap_angle(d[..., i])
    return d


def symmetrise(p: FloatArray) -> FloatArray:
    """``(P + P^T) / 2`` over the last two axes."""
    out: FloatArray = 0.5 * (p + np.swapaxes(p, -1, -2))
    return out


@dataclass
class BatchUKF:
    """An unscented Kalman filter for N independent systems of the same model.

    Args:
        points: Sigma points (dimension ``n``).
        fx: Transition ``fx(sigmas: (..., n), dt) -> (..., n)``.
        hx: Measurement ``hx(sigmas: (..., n)) -> (..., m)``.
        x_angles: Indices of angular state components (circular mean, wrapped residual).
        z_angles: Indices of angular measurement components.
        min_eigenvalue: Floor of a repaired covariance's eigenvalues.

    Attributes:
        repairs: How many covariances were repaired (see the module docstring).
    """

    points: MerweSigmaPoints
    fx: Transition
    hx: Measurement
    x_angles: tuple[int, ...] = ()
    z_angles: tuple[int, ...] = ()
    min_eigenvalue: float = 1e-9
    repairs: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        self._wm, self._wc = self.points.weights()

    # ------------------------------------------------------------------ sigma points
    def sigma_points(self, x: FloatArray, p: FloatArray) -> FloatArray:
        """Sigma points (N, 2n+1, n) of means ``x: (N, n)`` and covariances ``p: (N, n, n)``."""
        n = self.points.n
        lower = self._cholesky((n + self.points.lambda_) * p)
        rows = np.swapaxes(lower, 1, 2)  # rows of the upper factor U = L^T
        out = np.empty((x.shape[0], 2 * n + 1, n))
        out[:, 0] = x
        out[:, 1 : n + 1] = x[:, None, :] + rows
        out[:, n + 1 :] = x[:, None, :] - rows
        return out

    def _cholesky(self, a: FloatArray) -> FloatArray:
        a = symmetrise(a)
        bad_rows = np.flatnonzero(~np.all(np.isfinite(a), axis=(1, 2)))
        if bad_rows.size:  # some LAPACK builds return NaN factors instead of raising
            raise FilterDivergedError(bad_rows.tolist(), "covariance is not finite")
        try:
            lower: FloatArray = np.linalg.cholesky(a).astype(np.float64, copy=False)
            return lower
        except np.linalg.LinAlgError:
            pass
        out = np.empty_like(a)
        for i in range(a.shape[0]):  # rare path: find and repair the failing rows only
            try:
                out[i] = np.linalg.cholesky(a[i])
            except np.linalg.LinAlgError:
                w, v = np.linalg.eigh(a[i])
                floor = self.min_eigenvalue * max(1.0, float(np.max(np.abs(w))))
                fixed = (v * np.maximum(w, floor)) @ v.T
                out[i] = np.linalg.cholesky(symmetrise(fixed))
                self.repairs += 1
        return out

    # ------------------------------------------------------------------ transform
    def _unscented(
        self, sigmas: FloatArray, noise: FloatArray | None, angles: Sequence[int]
    ) -> tuple[FloatArray, FloatArray]:
        mean = _weighted_mean(sigmas, self._wm, angles)
        dev = _residual(sigmas, mean[:, None, :], angles)
        cov: FloatArray = np.einsum("s,nsi,nsj->nij", self._wc, dev, dev)
        if noise is not None:
            cov = cov + noise
        return mean, symmetrise(cov)

    # ------------------------------------------------------------------ filter steps
    def predict(
        self, x: FloatArray, p: FloatArray, dt: float, q: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Prior means (N, n) and covariances (N, n, n) after ``dt`` s with process noise ``q``.

        Args:
            x: Posterior means (N, n).
            p: Posterior covariances (N, n, n).
            dt: Time step, s.
            q: Additive process covariance, (N, n, n) or (n, n).
        """
        sigmas_f = self.fx(self.sigma_points(x, p), dt)
        x_prior, p_prior = self._unscented(sigmas_f, np.broadcast_to(q, p.shape), self.x_angles)
        self._check(x_prior, "predicted state")
        return x_prior, p_prior

    def update(
        self,
        x: FloatArray,
        p: FloatArray,
        z: FloatArray,
        r: FloatArray,
        mask: BoolArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Posterior from priors ``x, p`` and measurements ``z: (N, m)``.

        Args:
            x: Prior means (N, n).
            p: Prior covariances (N, n, n).
            z: Measurements (N, m); rows where ``mask`` is False are ignored.
            r: Measurement covariance, (N, m, m) or (m, m).
            mask: (N,) which rows have a measurement (default: all).

        Returns:
            Posterior means, posterior covariances, innovations ``z - z_hat`` (N, m) and
            innovation covariances ``S`` (N, m, m) (NaN rows where masked out).
        """
        sigmas = self.sigma_points(x, p)
        sigmas_h = self.hx(sigmas)
        m = sigmas_h.shape[-1]
        zp, s = self._unscented(sigmas_h, np.broadcast_to(r, (x.shape[0], m, m)), self.z_angles)
        dx = _residual(sigmas, x[:, None, :], self.x_angles)
        dz = _residual(sigmas_h, zp[:, None, :], self.z_angles)
        pxz = np.einsum("s,nsi,nsj->nij", self._wc, dx, dz)
        k = np.linalg.solve(s, np.swapaxes(pxz, 1, 2)).swapaxes(1, 2)  # Pxz S^-1 (S symmetric)
        y = _residual(np.asarray(z, dtype=np.float64), zp, self.z_angles)
        x_post = x + np.einsum("nij,nj->ni", k, y)
        for a in self.x_angles:
            x_post[:, a] = wrap_angle(x_post[:, a])
        p_post = symmetrise(p - np.einsum("nij,njk,nlk->nil", k, s, k))
        if mask is not None:
            keep = ~np.asarray(mask, dtype=bool)
            x_post[keep] = x[keep]
            p_post[keep] = p[keep]
            y[keep] = np.nan
            s = s.copy()
            s[keep] = np.nan
        self._check(x_post, "updated state")
        return x_post, p_post, y, s

    @staticmethod
    def _check(x: FloatArray, what: str) -> None:
        bad = ~np.all(np.isfinite(x), axis=1)
        if np.any(bad):
            raise FilterDivergedError(np.flatnonzero(bad).tolist(), f"{what} is not finite")
