"""predictor.metrics against values worked out by hand on tiny inputs."""

import math

import numpy as np
import pytest

from predictor.metrics import (
    ErrorSummary,
    nees_interval,
    position_errors,
    position_nees,
    summarise,
)

R2 = math.sqrt(2.0)


def test_position_errors_split_along_and_across_the_true_heading() -> None:
    true_xy = np.array([[10.0, -5.0], [10.0, -5.0], [0.0, 0.0], [1.0, 1.0], [2.0, 3.0]])
    d = np.array([[3.0, 4.0], [3.0, 4.0], [3.0, 4.0], [3.0, 4.0], [-1.0, 0.0]])
    heading = np.array([0.0, math.pi / 2, math.pi / 4, 3 * math.pi / 4, 0.0])
    lat, lon, euc = position_errors(true_xy + d, true_xy, heading)
    # lon = dx cos h + dy sin h, lat = -dx sin h + dy cos h (left of the heading positive)
    # h = 0:      lon 3, lat 4
    # h = pi/2:   lon 4, lat -3 -> 3
    # h = pi/4:   lon (3 + 4) / sqrt2 = 7 / sqrt2, lat (-3 + 4) / sqrt2 = 1 / sqrt2
    # h = 3 pi/4: lon (-3 + 4) / sqrt2 = 1 / sqrt2, lat (-3 - 4) / sqrt2 -> 7 / sqrt2
    # h = 0, d = (-1, 0): lon -1 -> 1 (a car behind its truth), lat 0
    np.testing.assert_allclose(lon, [3.0, 4.0, 7 / R2, 1 / R2, 1.0], atol=1e-12)
    np.testing.assert_allclose(lat, [4.0, 3.0, 1 / R2, 7 / R2, 0.0], atol=1e-12)
    np.testing.assert_allclose(euc, [5.0, 5.0, 5.0, 5.0, 1.0], atol=1e-12)
    # the split is a rotation: the two parts make up the Euclidean error
    np.testing.assert_allclose(lat**2 + lon**2, euc**2, atol=1e-12)


def test_position_nees_is_the_error_weighted_by_the_inverse_covariance() -> None:
    est = np.array([[1.0, 2.0], [1.0, 1.0], [5.0, 5.0]])
    true = np.array([[0.0, 0.0], [0.0, 0.0], [5.0, 5.0]])
    cov = np.array(
        [
            np.diag([1.0, 4.0]),
            [[2.0, 1.0], [1.0, 2.0]],
            np.eye(2),
        ]
    )
    # e = (1, 2), P = diag(1, 4): 1^2 / 1 + 2^2 / 4 = 2
    # e = (1, 1), P^-1 = [[2, -1], [-1, 2]] / 3: (2 - 1 - 1 + 2) / 3 = 2 / 3
    # e = 0: 0
    np.testing.assert_allclose(position_nees(est, true, cov), [2.0, 2 / 3, 0.0], atol=1e-12)


def _two_rows() -> tuple[np.ndarray, ...]:
    true_xy = np.array([[0.0, 0.0], [10.0, 10.0]])
    true_heading = np.array([0.0, -3.1])
    true_speed = np.array([5.0, 8.0])
    true_yaw = np.array([0.1, -0.2])
    est = np.array(
        [
            # 3 m ahead, 4 m left; heading 0.2 rad off; speed +1; yaw rate +0.3
            [3.0, 4.0, 0.2, 6.0, 0.4],
            # 1 m along -x (true heading -3.1: cos -0.99914, sin -0.04158);
            # heading 3.1 is 6.2 - 2 pi = -0.0831853 rad off after wrapping; speed -3;
            # yaw rate -0.1
            [9.0, 10.0, 3.1, 5.0, -0.3],
        ]
    )
    cov = np.zeros((2, 5, 5))
    cov[0, :2, :2] = np.diag([9.0, 16.0])
    cov[1, :2, :2] = np.diag([0.25, 1.0])
    for c in cov:
        c[2:, 2:] = np.eye(3)
    return est, cov, true_xy, true_heading, true_speed, true_yaw


def test_summarise_by_hand() -> None:
    est, cov, true_xy, true_heading, true_speed, true_yaw = _two_rows()
    s = summarise(est, cov, true_xy, true_heading, true_speed, true_yaw)
    assert isinstance(s, ErrorSummary)
    assert s.rows == 2
    # row 0: lon 3, lat 4, euc 5
    # row 1: d = (-1, 0), h = -3.1: lon = -cos(-3.1) = 0.999135, lat = sin(-3.1) -> 0.041581
    lon1, lat1 = -math.cos(-3.1), abs(math.sin(-3.1))
    assert lon1 == pytest.approx(0.9991351502732795)
    assert lat1 == pytest.approx(0.04158066243329049)
    assert s.longitudinal_mean == pytest.approx((3.0 + lon1) / 2, abs=1e-12)
    assert s.longitudinal_max == pytest.approx(3.0, abs=1e-12)
    assert s.lateral_mean == pytest.approx((4.0 + lat1) / 2, abs=1e-12)
    assert s.lateral_max == pytest.approx(4.0, abs=1e-12)
    assert s.euclidean_mean == pytest.approx(3.0, abs=1e-12)  # (5 + 1) / 2
    assert s.euclidean_max == pytest.approx(5.0, abs=1e-12)
    # speed errors +1, -3: sqrt((1 + 9) / 2) = sqrt 5
    assert s.speed_rmse == pytest.approx(math.sqrt(5.0), abs=1e-12)
    # yaw-rate errors +0.3, -0.1: sqrt((0.09 + 0.01) / 2) = sqrt 0.05
    assert s.yaw_rate_rmse == pytest.approx(math.sqrt(0.05), abs=1e-12)
    # heading errors 0.2 and 3.1 - (-3.1) - 2 pi = 6.2 - 2 pi (wrapped, not 6.2)
    wrapped = 6.2 - 2 * math.pi
    assert wrapped == pytest.approx(-0.0831853, abs=1e-7)
    assert s.heading_rmse == pytest.approx(math.sqrt((0.04 + wrapped**2) / 2), abs=1e-12)
    # NEES from the position block only: 3^2/9 + 4^2/16 = 2; (-1)^2/0.25 + 0 = 4; mean 3
    assert s.nees_mean == pytest.approx(3.0, abs=1e-12)
    # Table 2's column order: lateral mean, max, longitudinal mean, max, Euclidean mean, max
    assert s.as_row() == pytest.approx(
        [(4.0 + lat1) / 2, 4.0, (3.0 + lon1) / 2, 3.0, 3.0, 5.0], abs=1e-12
    )


def test_nees_interval_of_one_vehicle_is_the_chi2_2_quantiles() -> None:
    # chi-square with 2 dof is exponential with mean 2: ppf(q) = -2 ln(1 - q)
    lo, hi = nees_interval(1)
    assert lo == pytest.approx(-2 * math.log(0.975), rel=1e-9)  # 0.050636
    assert hi == pytest.approx(-2 * math.log(0.025), rel=1e-9)  # 7.377759
    lo, hi = nees_interval(1, confidence=0.5)
    assert lo == pytest.approx(-2 * math.log(0.75), rel=1e-9)  # 0.575364
    assert hi == pytest.approx(-2 * math.log(0.25), rel=1e-9)  # 2.772589
    # one degree of freedom: chi2(1) = Z^2 and P(Z^2 < z^2) = 2 Phi(z) - 1, so the 2.5%
    # quantile has Phi(z) = 0.5125 (z = 0.0125 / phi(0) * (1 + z^2 / 6) = 0.031338) and
    # the 97.5% one Phi(z) = 0.9875 (z = 2.241403)
    lo, hi = nees_interval(1, dof=1)
    assert lo == pytest.approx(0.031338**2, rel=1e-4)  # 0.000982
    assert hi == pytest.approx(2.241403**2, rel=1e-6)  # 5.023887


def test_nees_interval_of_many_vehicles_narrows_around_the_dof() -> None:
    # the average of M chi2(2) draws is chi2(2M) / M: mean 2, variance 2 (2M) / M^2 = 4 / M;
    # for M = 10000 nearly normal: 2 -+ 1.959964 * 2 / 100 = 2 -+ 0.0392 (the skewness
    # moves both ends up by ~ (z^2 - 1) / 150 * 0.02 ~ 0.0004)
    lo, hi = nees_interval(10000)
    assert lo == pytest.approx(2 - 0.0392, abs=1e-3)
    assert hi == pytest.approx(2 + 0.0392, abs=1e-3)
    assert hi - lo == pytest.approx(2 * 0.0392, rel=1e-3)
    lo10, hi10 = nees_interval(10)
    lo100, hi100 = nees_interval(100)
    assert lo10 < lo100 < 2 < hi100 < hi10
