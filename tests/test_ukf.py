"""Known-answer tests of the batched UKF (predictor.ukf) and the CTRV model (predictor.ctrv).

- filterpy's ``UnscentedKalmanFilter`` (one per vehicle, heading-aware mean, residual and
  add functions) is the oracle for one :class:`BatchUKF` holding all vehicles;
- on a linear model the UKF must equal the closed-form Kalman filter (the UT is exact);
- the CTRV transition against the paper's eqs. 7-8 and 10-12 written out by hand;
- masked updates, covariance repair, divergence errors and the sigma point weights.
"""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from predictor.ctrv import (
    ctrv_transition,
    ctrv_transition_noisy,
    noise_gain,
    process_covariance,
)
from predictor.tracks import wrap_angle
from predictor.ukf import BatchUKF, FilterDivergedError, MerweSigmaPoints

FloatArray = NDArray[np.float64]

DT = 0.1
ACCEL_STD = 1.0
YAW_ACCEL_STD = 0.8
R_CTRV = np.diag([0.25, 0.25, 0.25])  # paper eq. 14: std 0.5 m, 0.5 m, 0.5 rad


# ---------------------------------------------------------------------- helpers
def _circular_mean(sigmas: FloatArray, wm: FloatArray) -> FloatArray:
    """filterpy ``x_mean_fn`` / ``z_mean_fn``: weighted mean, circular for index 2."""
    mean: FloatArray = np.dot(wm, sigmas)
    mean[2] = np.arctan2(np.dot(wm, np.sin(sigmas[:, 2])), np.dot(wm, np.cos(sigmas[:, 2])))
    return mean


def _residual(a: FloatArray, b: FloatArray) -> FloatArray:
    """filterpy ``residual_x`` / ``residual_z`` / sigma ``subtract``: index 2 wrapped."""
    d = np.asarray(a, dtype=np.float64) - b
    d[2] = wrap_angle(d[2])
    return d


def _state_add(a: FloatArray, b: FloatArray) -> FloatArray:
    """filterpy ``state_add``: index 2 wrapped."""
    s = np.asarray(a, dtype=np.float64) + b
    s[2] = wrap_angle(s[2])
    return s


def _hx_batch(sigmas: FloatArray) -> FloatArray:
    out: FloatArray = sigmas[..., :3].copy()
    return out


def _hx_single(s: FloatArray) -> FloatArray:
    out: FloatArray = s[:3].copy()
    return out


def _filterpy_ctrv(
    x0: FloatArray, p0: FloatArray, alpha: float, beta: float, kappa: float
) -> UnscentedKalmanFilter:
    f = UnscentedKalmanFilter(
        dim_x=5,
        dim_z=3,
        dt=DT,
        hx=_hx_single,
        fx=ctrv_transition,
        points=MerweScaledSigmaPoints(5, alpha, beta, kappa, subtract=_residual),
        x_mean_fn=_circular_mean,
        z_mean_fn=_circular_mean,
        residual_x=_residual,
        residual_z=_residual,
        state_add=_state_add,
    )
    f.x = x0.copy()
    f.P = p0.copy()
    f.R = R_CTRV.copy()
    return f


def _ctrv_batch(alpha: float = 0.5, beta: float = 2.0, kappa: float = -2.0) -> BatchUKF:
    return BatchUKF(
        MerweSigmaPoints(5, alpha, beta, kappa),
        ctrv_transition,
        _hx_batch,
        x_angles=(2,),
        z_angles=(2,),
    )


def _wrapped_diff(a: FloatArray, b: FloatArray) -> FloatArray:
    d = np.asarray(a - b, dtype=np.float64)
    d[..., 2] = wrap_angle(d[..., 2])
    return d


def _random_spd(rng: np.random.Generator, n: int, n_mats: int) -> FloatArray:
    a = rng.normal(size=(n_mats, n, n))
    out: FloatArray = a @ np.swapaxes(a, 1, 2) + 0.5 * np.eye(n)
    return out


# Truth of the filterpy comparison: [x m, y m, theta rad, v m/s, omega rad/s].
TRUTH0 = np.array(
    [
        [0.0, 0.0, np.pi - 0.02, 8.0, 0.0],  # straight, omega exactly 0, heading at +-pi
        [10.0, 5.0, 2.9, 10.0, 0.4],  # left turn, crosses +pi -> -pi
        [-5.0, 3.0, -2.9, 9.0, -0.3],  # right turn, crosses -pi -> +pi
        [3.0, -8.0, 0.0, 12.0, 0.05],  # gentle curve
        [20.0, 20.0, 1.0, 3.0, 1.0],  # tight slow circle (many crossings)
        [-20.0, 0.0, 1.0, 6.0, -0.8],  # tight right circle
        [0.0, 30.0, -3.1, 0.5, 0.2],  # nearly standing, heading near -pi
        [5.0, 5.0, -1.5, 14.0, -0.1],  # fast, gentle right curve
    ]
)


# ---------------------------------------------------------------------- filterpy oracle
# (alpha, beta, kappa, atol). alpha = 1e-3 is numerically too extreme for 1e-8: then
# Wm[0] = 1 - 1/alpha^2 ~ -1e6 and the weighted mean is a difference of terms of size
# 1e6 * |x| with positions up to ~300 m, so two correct implementations that merely sum
# in a different order (einsum here, np.dot in filterpy) differ by ~1e6 * eps * 300 m
# ~ 1e-7 m (measured here: 1.4e-7 at alpha = 1e-3, 1.3e-9 at alpha = 1e-2, ~1e-12 at
# alpha = 0.3 and 0.5: the 1/alpha^2 scaling of rounding). The 1e-8 check therefore uses
# (0.3, 2, 0); alpha = 1e-3 is still run, with a tolerance of 1e-6 that this rounding
# argument explains, so that a real disagreement (>> 1e-6) is still caught.
ORACLE_SETTINGS = [
    pytest.param(0.5, 2.0, -2.0, 1e-8, id="alpha0.5-kappa-2"),
    pytest.param(0.3, 2.0, 0.0, 1e-8, id="alpha0.3-kappa0"),
    pytest.param(1e-3, 2.0, 0.0, 1e-6, id="alpha1e-3-kappa0-rounding-bound"),
]


@pytest.mark.parametrize(("alpha", "beta", "kappa", "atol"), ORACLE_SETTINGS)
def test_batch_ukf_matches_filterpy_ctrv(
    alpha: float, beta: float, kappa: float, atol: float
) -> None:
    rng = np.random.default_rng(20240611)
    n_veh = len(TRUTH0)
    truth = TRUTH0.copy()
    x = truth + rng.normal(0.0, [0.5, 0.5, 0.2, 1.0, 0.1], truth.shape)
    x[:, 2] = wrap_angle(x[:, 2])
    p = np.tile(np.diag([0.5, 0.5, 0.1, 2.0, 0.05]), (n_veh, 1, 1))
    filters = [_filterpy_ctrv(x[i], p[i], alpha, beta, kappa) for i in range(n_veh)]
    ukf = _ctrv_batch(alpha, beta, kappa)

    crossings = np.zeros(n_veh, dtype=int)
    worst = 0.0
    for step in range(300):
        # Q at each filter's own current posterior heading
        q = process_covariance(x[:, 2], DT, ACCEL_STD, YAW_ACCEL_STD)
        for f in filters:
            f.Q = process_covariance(np.array([f.x[2]]), DT, ACCEL_STD, YAW_ACCEL_STD)[0]
            f.predict()
        x, p = ukf.predict(x, p, DT, q)
        fx = np.array([f.x for f in filters])
        fp = np.array([f.P for f in filters])
        np.testing.assert_allclose(
            _wrapped_diff(x, fx), 0.0, rtol=0, atol=atol, err_msg=f"prior x, step {step}"
        )
        np.testing.assert_allclose(p, fp, rtol=0, atol=atol, err_msg=f"prior P, step {step}")

        new_truth = ctrv_transition(truth, DT)
        crossings += np.abs(new_truth[:, 2] - truth[:, 2]) > np.pi
        truth = new_truth
        z = truth[:, :3] + rng.normal(0.0, 0.5, (n_veh, 3))
        z[:, 2] = wrap_angle(z[:, 2])

        for i, f in enumerate(filters):
            f.update(z[i])
        x, p, y, s = ukf.update(x, p, z, R_CTRV)
        fx = np.array([f.x for f in filters])
        fp = np.array([f.P for f in filters])
        fy = np.array([f.y for f in filters])
        fs = np.array([f.S for f in filters])
        dx = _wrapped_diff(x, fx)
        np.testing.assert_allclose(dx, 0.0, rtol=0, atol=atol, err_msg=f"x, step {step}")
        np.testing.assert_allclose(p, fp, rtol=0, atol=atol, err_msg=f"P, step {step}")
        np.testing.assert_allclose(
            _wrapped_diff(y, fy), 0.0, rtol=0, atol=atol, err_msg=f"y, step {step}"
        )
        np.testing.assert_allclose(s, fs, rtol=0, atol=atol, err_msg=f"S, step {step}")
        worst = max(worst, float(np.abs(dx).max()), float(np.abs(p - fp).max()))
        assert np.all(np.abs(x[:, 2]) <= np.pi)

    # the scenario did what it is meant to exercise
    assert TRUTH0[0, 4] == 0.0 and truth[0, 4] == 0.0
    assert crossings[1] >= 1 and crossings[2] >= 1 and crossings[4] >= 2
    # and the filters track (agreement of two diverged filters would prove little)
    assert np.all(np.hypot(*(x[:, :2] - truth[:, :2]).T) < 3.0)
    assert worst <= atol


def test_filterpy_comparison_detects_a_wrong_filter() -> None:
    """The oracle comparison is sensitive: a different beta is far outside 1e-8."""
    rng = np.random.default_rng(3)
    x = TRUTH0.copy()
    p = np.tile(np.diag([0.5, 0.5, 0.1, 2.0, 0.05]), (len(x), 1, 1))
    f = _filterpy_ctrv(x[1], p[1], 0.5, 2.0, -2.0)
    ukf = _ctrv_batch(0.5, 0.0, -2.0)  # beta 0 instead of 2
    f.Q = process_covariance(np.array([x[1, 2]]), DT, ACCEL_STD, YAW_ACCEL_STD)[0]
    f.predict()
    xb, pb = ukf.predict(x, p, DT, process_covariance(x[:, 2], DT, ACCEL_STD, YAW_ACCEL_STD))
    z = x[:, :3] + rng.normal(0.0, 0.5, (len(x), 3))
    f.update(z[1])
    xb, pb, _, _ = ukf.update(xb, pb, z, R_CTRV)
    assert np.abs(pb[1] - f.P).max() > 1e-6


# ---------------------------------------------------------------------- masked update
def test_masked_update_keeps_prior_and_gives_nan_innovations() -> None:
    rng = np.random.default_rng(7)
    n_veh = 6
    x = TRUTH0[:n_veh].copy()
    p = _random_spd(rng, 5, n_veh) * 0.1
    z = x[:, :3] + rng.normal(0.0, 0.5, (n_veh, 3))
    mask = np.array([True, False, True, False, False, True])
    z_masked = z.copy()
    z_masked[~mask] = np.nan  # absent measurements may be garbage: they must be ignored
    ukf = _ctrv_batch()

    xm, pm, ym, sm = ukf.update(x, p, z_masked, R_CTRV, mask=mask)
    x_all, p_all, y_all, s_all = ukf.update(x, p, z, R_CTRV)

    # unmeasured rows: prior bit for bit, NaN innovations and S
    assert np.array_equal(xm[~mask], x[~mask])
    assert np.array_equal(pm[~mask], p[~mask])
    assert np.all(np.isnan(ym[~mask]))
    assert np.all(np.isnan(sm[~mask]))
    # measured rows: the same as without a mask, and really updated
    np.testing.assert_allclose(xm[mask], x_all[mask], rtol=0, atol=1e-12)
    np.testing.assert_allclose(pm[mask], p_all[mask], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ym[mask], y_all[mask], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sm[mask], s_all[mask], rtol=0, atol=1e-12)
    assert np.all(np.isfinite(ym[mask])) and np.all(np.isfinite(sm[mask]))
    assert np.all(np.abs(xm[mask] - x[mask]).max(axis=1) > 1e-6)
    # and rows are independent: updating only the measured rows gives the same
    xs, ps, _, _ = ukf.update(x[mask], p[mask], z[mask], R_CTRV)
    np.testing.assert_allclose(xs, xm[mask], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ps, pm[mask], rtol=0, atol=1e-12)
    # the inputs are not modified
    assert np.array_equal(x, TRUTH0[:n_veh])


def test_all_rows_masked_out() -> None:
    rng = np.random.default_rng(8)
    x = TRUTH0.copy()
    p = _random_spd(rng, 5, len(x)) * 0.1
    z = x[:, :3] + 1.0
    xm, pm, ym, sm = _ctrv_batch().update(x, p, z, R_CTRV, mask=np.zeros(len(x), dtype=bool))
    assert np.array_equal(xm, x) and np.array_equal(pm, p)
    assert np.all(np.isnan(ym)) and np.all(np.isnan(sm))


# ---------------------------------------------------------------------- linear model: KF
def _cv_matrices(dt: float) -> tuple[FloatArray, FloatArray]:
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt
    h = np.zeros((2, 4))
    h[0, 0] = h[1, 1] = 1.0
    return f, h


@pytest.mark.parametrize(
    ("alpha", "beta", "kappa"), [(0.5, 2.0, -2.0), (1.0, 2.0, 0.0), (0.3, 0.0, 1.0)]
)
def test_ukf_equals_kalman_filter_on_linear_model(alpha: float, beta: float, kappa: float) -> None:
    rng = np.random.default_rng(11)
    dt, n_veh = 0.1, 7
    f_mat, h_mat = _cv_matrices(dt)

    def fx(s: FloatArray, step: float) -> FloatArray:
        fs, _ = _cv_matrices(step)
        out: FloatArray = s @ fs.T
        return out

    def hx(s: FloatArray) -> FloatArray:
        out: FloatArray = s[..., :2].copy()
        return out

    g = np.array([[0.5 * dt**2, 0.0], [0.0, 0.5 * dt**2], [dt, 0.0], [0.0, dt]])
    accel_var = rng.uniform(0.1, 4.0, n_veh)  # a different Q for every vehicle
    q = np.einsum("ik,n,jk->nij", g, accel_var, g)
    r = np.diag([0.3, 0.2])
    ukf = BatchUKF(MerweSigmaPoints(4, alpha, beta, kappa), fx, hx)

    truth = np.column_stack(
        [rng.normal(0, 20, n_veh), rng.normal(0, 20, n_veh), rng.normal(0, 8, (n_veh, 2))]
    )
    x_u = truth + rng.normal(0.0, 1.0, truth.shape)
    p_u = np.tile(np.diag([1.0, 1.0, 4.0, 4.0]), (n_veh, 1, 1))
    x_k, p_k = x_u.copy(), p_u.copy()
    for step in range(100):
        truth = truth @ f_mat.T
        truth[:, 2:] += rng.normal(0.0, 0.3, (n_veh, 2))
        z = truth[:, :2] + rng.normal(0.0, 0.5, (n_veh, 2))

        x_u, p_u = ukf.predict(x_u, p_u, dt, q)
        x_k = x_k @ f_mat.T
        p_k = f_mat @ p_k @ f_mat.T + q
        np.testing.assert_allclose(x_u, x_k, rtol=0, atol=1e-9, err_msg=f"prior x {step}")
        np.testing.assert_allclose(p_u, p_k, rtol=0, atol=1e-9, err_msg=f"prior P {step}")

        x_u, p_u, y_u, s_u = ukf.update(x_u, p_u, z, r)
        s_k = h_mat @ p_k @ h_mat.T + r
        k_gain = p_k @ h_mat.T @ np.linalg.inv(s_k)
        y_k = z - x_k @ h_mat.T
        x_k = x_k + np.einsum("nij,nj->ni", k_gain, y_k)
        p_k = p_k - k_gain @ s_k @ np.swapaxes(k_gain, 1, 2)
        p_k = 0.5 * (p_k + np.swapaxes(p_k, 1, 2))
        np.testing.assert_allclose(y_u, y_k, rtol=0, atol=1e-9, err_msg=f"y {step}")
        np.testing.assert_allclose(s_u, s_k, rtol=0, atol=1e-9, err_msg=f"S {step}")
        np.testing.assert_allclose(x_u, x_k, rtol=0, atol=1e-9, err_msg=f"x {step}")
        np.testing.assert_allclose(p_u, p_k, rtol=0, atol=1e-9, err_msg=f"P {step}")
    assert ukf.repairs == 0
    assert np.all(np.abs(x_u[:, :2] - truth[:, :2]) < 3.0)


# ---------------------------------------------------------------------- CTRV model
def _straight_line(s: FloatArray, dt: float) -> FloatArray:
    """Paper eq. 8 (omega = 0)."""
    th, v, w = s[..., 2], s[..., 3], s[..., 4]
    out = s.copy()
    out[..., 0] = s[..., 0] + v * dt * np.cos(th)
    out[..., 1] = s[..., 1] + v * dt * np.sin(th)
    out[..., 2] = wrap_angle(th + w * dt)
    return out


def _turning(s: FloatArray, dt: float) -> FloatArray:
    """Paper eq. 7 (omega != 0)."""
    th, v, w = s[..., 2], s[..., 3], s[..., 4]
    out = s.copy()
    out[..., 0] = s[..., 0] + v / w * (np.sin(w * dt + th) - np.sin(th))
    out[..., 1] = s[..., 1] + v / w * (-np.cos(w * dt + th) + np.cos(th))
    out[..., 2] = wrap_angle(th + w * dt)
    return out


def _ctrv_states(omega: float) -> FloatArray:
    th = np.array([0.0, 0.7, -2.0, np.pi, -np.pi + 1e-3, 3.1])
    v = np.array([10.0, 0.0, 3.0, 15.0, 25.0, 1.0])
    return np.column_stack([th * 10, -th * 5, th, v, np.full_like(th, omega)])


def test_ctrv_continuous_at_zero_yaw_rate() -> None:
    dt = 0.1
    ref = _straight_line(_ctrv_states(0.0), dt)
    for omega in (1e-9, 0.0, -1e-9):
        out = ctrv_transition(_ctrv_states(omega), dt)
        d = _wrapped_diff(out, ref)
        d[:, 4] = 0.0  # omega itself is the input that differs
        np.testing.assert_allclose(d, 0.0, rtol=0, atol=1e-9, err_msg=f"omega={omega}")
    # omega exactly 0 is the straight line to rounding, not only to 1e-9
    d0 = _wrapped_diff(ctrv_transition(_ctrv_states(0.0), dt), ref)
    np.testing.assert_allclose(d0, 0.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("dt", [0.1, 0.5, 1.0])
@pytest.mark.parametrize("omega", [1e-9, -1e-9, 1e-7])
def test_ctrv_small_yaw_rate_has_the_right_slope(dt: float, omega: float) -> None:
    """Near omega = 0 the position moves off the straight line by v dt^2 omega / 2 (normal).

    (So 1e-9 agreement with eq. 8 at omega = 1e-9 only holds for v dt^2 / 2 < 1: at
    v = 25 m/s and dt = 1 s the true offset is 1.25e-8 m.) Eq. 7 written naively loses
    ~ v / omega * eps here; the closed form must not.
    """
    s = _ctrv_states(omega)
    th, v = s[:, 2], s[:, 3]
    expected = _straight_line(s, dt)
    expected[:, 0] -= 0.5 * v * dt**2 * omega * np.sin(th)
    expected[:, 1] += 0.5 * v * dt**2 * omega * np.cos(th)
    d = _wrapped_diff(ctrv_transition(s, dt), expected)
    # second-order term v dt^3 omega^2 / 6 is < 1e-13 here
    np.testing.assert_allclose(d, 0.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("omega", [0.5, -0.5, 2.0])
def test_ctrv_matches_turning_formula(omega: float) -> None:
    s = _ctrv_states(omega)
    for dt in (0.1, 1.0):
        d = _wrapped_diff(ctrv_transition(s, dt), _turning(s, dt))
        np.testing.assert_allclose(d, 0.0, rtol=0, atol=1e-12)
        # and the turn is visibly not the straight line (the test can tell them apart)
        moving = s[:, 3] > 0
        d_straight = _wrapped_diff(ctrv_transition(s, dt), _straight_line(s, dt))
        assert np.all(np.abs(d_straight[moving, :2]).max(axis=1) > 1e-4)


@settings(max_examples=200, deadline=None)
@given(
    theta=st.floats(-np.pi, np.pi),
    v=st.floats(0.0, 40.0),
    omega=st.floats(1e-3, 3.0),
    sign=st.sampled_from([-1.0, 1.0]),
    dt=st.floats(0.01, 1.0),
)
def test_ctrv_closed_form_property(
    theta: float, v: float, omega: float, sign: float, dt: float
) -> None:
    s = np.array([[1.0, -2.0, theta, v, sign * omega]])
    d = _wrapped_diff(ctrv_transition(s, dt), _turning(s, dt))
    # eq. 7 itself loses ~ v/omega * eps; the closed form does not
    np.testing.assert_allclose(d, 0.0, rtol=0, atol=1e-12 * (1.0 + v / omega))


def test_ctrv_any_leading_shape_and_no_mutation() -> None:
    rng = np.random.default_rng(5)
    s = np.column_stack(
        [
            rng.normal(0, 10, 12),
            rng.normal(0, 10, 12),
            rng.uniform(-np.pi, np.pi, 12),
            rng.uniform(0, 20, 12),
            rng.normal(0, 0.5, 12),
        ]
    ).reshape(3, 4, 5)
    before = s.copy()
    out = ctrv_transition(s, 0.2)
    assert out.shape == (3, 4, 5)
    assert np.array_equal(s, before)
    for i in range(3):
        assert np.array_equal(out[i], ctrv_transition(s[i], 0.2))
    assert np.array_equal(out[1, 2], ctrv_transition(s[1, 2], 0.2))
    assert np.all(np.abs(out[..., 2]) <= np.pi)
    assert np.array_equal(out[..., 3:], s[..., 3:])  # v and omega are constant


def test_ctrv_noisy_with_zero_noise_equals_noiseless() -> None:
    s = np.vstack([_ctrv_states(0.0), _ctrv_states(0.5), _ctrv_states(-1e-9)])
    for dt in (0.1, 0.7):
        assert np.array_equal(
            ctrv_transition_noisy(s, dt, np.zeros((len(s), 2))), ctrv_transition(s, dt)
        )


def test_ctrv_noisy_matches_eq10() -> None:
    s = _ctrv_states(0.3)
    rng = np.random.default_rng(9)
    noise = rng.normal(0.0, [2.0, 1.0], (len(s), 2))
    dt = 0.25
    a, w = noise[:, 0], noise[:, 1]
    expected = ctrv_transition(s, dt)
    expected[:, 0] += 0.5 * dt**2 * np.cos(s[:, 2]) * a
    expected[:, 1] += 0.5 * dt**2 * np.sin(s[:, 2]) * a
    expected[:, 2] = wrap_angle(expected[:, 2] + 0.5 * dt**2 * w)
    expected[:, 3] += dt * a
    expected[:, 4] += dt * w
    d = _wrapped_diff(ctrv_transition_noisy(s, dt, noise), expected)
    np.testing.assert_allclose(d, 0.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("theta", [0.0, 0.83, -2.4, np.pi])
def test_process_covariance_is_g_cov_gt(theta: float) -> None:
    dt, sa, sw = 0.1, 1.7, 0.6
    c, s = np.cos(theta), np.sin(theta)
    g = np.array(  # eq. 11, by hand
        [
            [0.5 * dt**2 * c, 0.0],
            [0.5 * dt**2 * s, 0.0],
            [0.0, 0.5 * dt**2],
            [dt, 0.0],
            [0.0, dt],
        ]
    )
    expected = g @ np.diag([sa**2, sw**2]) @ g.T
    q = process_covariance(np.array([theta]), dt, sa, sw)
    assert q.shape == (1, 5, 5)
    np.testing.assert_allclose(q[0], expected, rtol=1e-14, atol=1e-18)
    np.testing.assert_allclose(noise_gain(np.array([theta]), dt)[0], g, rtol=0, atol=1e-18)
    np.testing.assert_allclose(q[0], q[0].T, rtol=0, atol=1e-18)
    eig = np.linalg.eigvalsh(q[0])
    assert eig.min() >= -1e-15 * eig.max()
    assert np.linalg.matrix_rank(q[0], tol=1e-12 * eig.max()) == 2  # two noise inputs


def test_process_covariance_batched_equals_single() -> None:
    th = np.linspace(-np.pi, np.pi, 9)
    q = process_covariance(th, 0.1, 0.9, 0.4)
    assert q.shape == (9, 5, 5)
    for i, t in enumerate(th):
        assert np.allclose(q[i], process_covariance(np.array([t]), 0.1, 0.9, 0.4)[0], 0, 0)


# ---------------------------------------------------------------------- covariance repair
def _with_eigenvalues(rng: np.random.Generator, eig: FloatArray) -> FloatArray:
    v, _ = np.linalg.qr(rng.normal(size=(len(eig), len(eig))))
    out: FloatArray = (v * eig) @ v.T
    return 0.5 * (out + out.T)


def _sigma_cov(ukf: BatchUKF, sigmas: FloatArray, x: FloatArray) -> FloatArray:
    _, wc = ukf.points.weights()
    d = sigmas - x[:, None, :]
    out: FloatArray = np.einsum("s,nsi,nsj->nij", wc, d, d)
    return out


def test_slightly_non_pd_covariance_is_repaired_and_counted() -> None:
    rng = np.random.default_rng(13)
    ukf = BatchUKF(MerweSigmaPoints(5, 0.5, 2.0, -2.0), lambda s, dt: s, _hx_batch)
    good = _random_spd(rng, 5, 3) * 0.1
    bad = _with_eigenvalues(rng, np.array([2.0, 1.0, 0.5, 0.1, -1e-12]))
    with pytest.raises(np.linalg.LinAlgError):  # the precondition: Cholesky fails
        np.linalg.cholesky(bad)
    p = np.stack([good[0], bad, good[1], good[2]])
    x = rng.normal(size=(4, 5))
    assert ukf.repairs == 0

    sig = ukf.sigma_points(x, p)

    assert ukf.repairs == 1  # only the bad row counts
    assert sig.shape == (4, 11, 5) and np.all(np.isfinite(sig))
    # healthy rows are exactly what they are without the bad row
    healthy = ukf.sigma_points(x[[0, 2, 3]], p[[0, 2, 3]])
    assert ukf.repairs == 1
    np.testing.assert_allclose(sig[[0, 2, 3]], healthy, rtol=0, atol=1e-15)
    # the repaired row's points still describe (nearly) the same covariance
    np.testing.assert_allclose(_sigma_cov(ukf, sig[1:2], x[1:2])[0], bad, rtol=0, atol=1e-8)
    # and the filter steps go on through it
    xp, pp = ukf.predict(x, p, 0.1, np.eye(5) * 1e-3)
    assert np.all(np.isfinite(xp)) and np.all(np.isfinite(pp))
    assert ukf.repairs == 2


def test_slightly_asymmetric_covariance_needs_no_repair() -> None:
    rng = np.random.default_rng(14)
    ukf = _ctrv_batch()
    p = _random_spd(rng, 5, 2)
    p[:, 0, 1] += 1e-10  # filterpy's Cholesky would see a non-symmetric matrix
    sig = ukf.sigma_points(TRUTH0[:2], p)
    assert ukf.repairs == 0 and np.all(np.isfinite(sig))


@pytest.mark.parametrize("bad_value", [np.nan, np.inf])
def test_non_finite_covariance_raises_naming_the_row(bad_value: float) -> None:
    rng = np.random.default_rng(15)
    ukf = _ctrv_batch()
    x = TRUTH0[:5].copy()
    p = _random_spd(rng, 5, 5) * 0.1
    p[3, 2, 2] = bad_value
    q = process_covariance(x[:, 2], DT, ACCEL_STD, YAW_ACCEL_STD)
    with np.errstate(invalid="ignore"), pytest.raises(FilterDivergedError, match=r"\[3\]") as info:
        ukf.predict(x, p, DT, q)
    assert info.value.rows == [3]
    with np.errstate(invalid="ignore"), pytest.raises(FilterDivergedError, match=r"\[3\]") as info:
        ukf.update(x, p, x[:, :3], R_CTRV)
    assert info.value.rows == [3]
    assert isinstance(info.value, FloatingPointError)


def test_non_finite_covariance_with_a_non_pd_row_raises_not_repairs() -> None:
    """When Cholesky fails, the NaN row is reported instead of being 'repaired'."""
    rng = np.random.default_rng(16)
    ukf = _ctrv_batch()
    x = TRUTH0[:4].copy()
    p = _random_spd(rng, 5, 4) * 0.1
    p[0] = _with_eigenvalues(rng, np.array([1.0, 1.0, 1.0, 1.0, -0.5]))  # Cholesky fails
    p[2, 1, 1] = np.nan
    with pytest.raises(FilterDivergedError, match=r"\[2\]") as info:
        ukf.sigma_points(x, p)
    assert info.value.rows == [2]
    assert "covariance" in str(info.value)


# ---------------------------------------------------------------------- sigma points
SIGMA_SETTINGS = [(0.5, 2.0, -2.0), (1e-3, 2.0, 0.0), (1.0, 0.0, 3.0), (0.3, 2.0, 1.0)]


@pytest.mark.parametrize(("alpha", "beta", "kappa"), SIGMA_SETTINGS)
def test_weights_sum_and_match_filterpy(alpha: float, beta: float, kappa: float) -> None:
    pts = MerweSigmaPoints(5, alpha, beta, kappa)
    wm, wc = pts.weights()
    assert wm.shape == wc.shape == (11,) and pts.num_points == 11
    assert abs(wm.sum() - 1.0) < 1e-9 * max(1.0, abs(wm[0]))
    assert abs(wc.sum() - (2.0 - alpha**2 + beta)) < 1e-9 * max(1.0, abs(wc[0]))
    assert np.allclose(wm[1:], wm[1]) and np.allclose(wc[1:], wm[1:])
    assert pts.lambda_ == pytest.approx(alpha**2 * (5 + kappa) - 5, rel=1e-15)
    ref = MerweScaledSigmaPoints(5, alpha, beta, kappa)
    np.testing.assert_allclose(wm, ref.Wm, rtol=1e-13, atol=0)
    np.testing.assert_allclose(wc, ref.Wc, rtol=1e-13, atol=0)


@pytest.mark.parametrize(("alpha", "beta", "kappa"), SIGMA_SETTINGS)
def test_sigma_points_reproduce_gaussian(alpha: float, beta: float, kappa: float) -> None:
    rng = np.random.default_rng(17)
    n, n_veh = 5, 4
    x = rng.normal(0.0, 3.0, (n_veh, n))
    p = _random_spd(rng, n, n_veh)
    ukf = BatchUKF(MerweSigmaPoints(n, alpha, beta, kappa), lambda s, dt: s, _hx_batch)
    wm, _ = ukf.points.weights()
    sig = ukf.sigma_points(x, p)
    assert sig.shape == (n_veh, 2 * n + 1, n)
    mean = np.einsum("s,nsd->nd", wm, sig)
    tol = 1e-12 * max(1.0, abs(wm[0]))  # cancellation grows with |Wm[0]| ~ 1/alpha^2
    np.testing.assert_allclose(mean, x, rtol=0, atol=tol * 10)
    np.testing.assert_allclose(_sigma_cov(ukf, sig, x), p, rtol=0, atol=1e-12 * p.max())
    # the same points as filterpy's (upper Cholesky rows)
    ref = MerweScaledSigmaPoints(n, alpha, beta, kappa)
    for i in range(n_veh):
        np.testing.assert_allclose(sig[i], ref.sigma_points(x[i], p[i]), rtol=0, atol=1e-12)
    # the identity "transition" through predict gives back P + Q, x
    xp, pp = ukf.predict(x, p, 0.1, np.zeros((n, n)))
    np.testing.assert_allclose(xp, x, rtol=0, atol=tol * 10)
    np.testing.assert_allclose(pp, p, rtol=0, atol=1e-12 * p.max() + tol * 100)


@pytest.mark.parametrize(
    ("kwargs", "what"),
    [
        ({"n": 5, "alpha": 0.0}, "alpha"),
        ({"n": 5, "alpha": -0.5}, "alpha"),
        ({"n": 5, "alpha": float("nan")}, "alpha"),
        ({"n": 5, "alpha": 0.5, "kappa": -5.0}, "n \\+ lambda"),
        ({"n": 5, "alpha": 1.0, "kappa": -6.0}, "n \\+ lambda"),
        ({"n": 0}, "dimension"),
    ],
)
def test_invalid_sigma_point_parameters(kwargs: dict[str, float], what: str) -> None:
    with pytest.raises(ValueError, match=what):
        MerweSigmaPoints(**kwargs)  # type: ignore[arg-type]
