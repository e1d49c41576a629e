"""Accuracy of estimates against ground truth (the paper's Table 2 columns, and more).

Position errors are split in the true vehicle's frame: longitudinal along its true
heading, lateral across it (the paper's Table 2); the Euclidean error is their norm.
Speed and yaw-rate errors are root mean squares. NEES (normalised estimation error
squared) checks consistency: ``e^T P^-1 e`` of the position error with the filter's
position covariance is chi-square with 2 degrees of freedom when the filter is
consistent, so its average over M independent vehicles lies in
``[chi2.ppf(0.025, 2M) / M, chi2.ppf(0.975, 2M) / M]`` with 95% probability.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from predictor.tracks import wrap_angle

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ErrorSummary:
    """Errors over a set of rows (m, m/s, rad/s)."""

    rows: int
    lateral_mean: float
    lateral_max: float
    longitudinal_mean: float
    longitudinal_max: float
    euclidean_mean: float
    euclidean_max: float
    speed_rmse: float
    yaw_rate_rmse: float
    heading_rmse: float
    nees_mean: float

    def as_row(self) -> list[float]:
        """The paper's six Table 2 columns."""
        return [self.lateral_mean, self.lateral_max, self.longitudinal_mean,
                self.longitudinal_max, self.euclidean_mean, self.euclidean_max]  # fmt: skip


def position_errors(
    est_xy: FloatArray, true_xy: FloatArray, true_heading: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Absolute lateral, absolute longitudinal and Euclidean errors (N,), m."""
    d = np.asarray(est_xy) - np.asarray(true_xy)
    c, s = np.cos(true_heading), np.sin(true_heading)
    lon = d[:, 0] * c + d[:, 1] * s
    lat = -d[:, 0] * s + d[:, 1] * c
    return np.abs(lat), np.abs(lon), np.hypot(d[:, 0], d[:, 1])


def position_nees(est_xy: FloatArray, true_xy: FloatArray, cov_xy: FloatArray) -> FloatArray:
    """``e^T P^-1 e`` per row for position errors and (N, 2, 2) position covariances."""
    e = np.asarray(est_xy) - np.asarray(true_xy)
    sol = np.linalg.solve(cov_xy, e[..., None])[..., 0]
    out: FloatArray = np.einsum("ni,ni->n", e, sol)
    return out


def summarise(
    est: FloatArray, cov: FloatArray, true_xy: FloatArray, true_heading: FloatArray,
    true_speed: FloatArray, true_yaw_rate: FloatArray,
) -> ErrorSummary:  # fmt: skip
    """Errors of states ``est: (N, 5)`` with covariances ``cov: (N, 5, 5)`` against truth."""
    lat, lon, euc = position_errors(est[:, :2], true_xy, true_heading)
    nees = position_nees(est[:, :2], true_xy, cov[:, :2, :2])
    return ErrorSummary(
        rows=len(est),
        lateral_mean=float(np.mean(lat)),
        lateral_max=float(np.max(lat)),
        longitudinal_mean=float(np.mean(lon)),
        longitudinal_max=float(np.max(lon)),
        euclidean_mean=float(np.mean(euc)),
        euclidean_max=float(np.max(euc)),
        speed_rmse=float(np.sqrt(np.mean((est[:, 3] - true_speed) ** 2))),
        yaw_rate_rmse=float(np.sqrt(np.mean((est[:, 4] - true_yaw_rate) ** 2))),
        heading_rmse=float(np.sqrt(np.mean(wrap_angle(est[:, 2] - true_heading) ** 2))),
        nees_mean=float(np.mean(nees)),
    )


def nees_interval(vehicles: int, dof: int = 2, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided interval of the average NEES over ``vehicles`` independent runs."""
    lo = stats.chi2.ppf((1 - confidence) / 2, dof * vehicles) / vehicles
    hi = stats.chi2.ppf(1 - (1 - confidence) / 2, dof * vehicles) / vehicles
    return float(lo), float(hi)
