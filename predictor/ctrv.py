"""The constant turn rate and velocity (CTRV) model, vectorised over vehicles.

State (paper eq. 6), vehicle axis first: ``states: (N, 5) [x m, y m, theta rad, v m/s,
omega rad/s]``; heading ``theta`` counter-clockwise from +x.

The transition is the paper's eqs. 7-8 written in one closed form that is exact for
every omega and continuous (indeed smooth) as omega -> 0, so there is no threshold
and no jump between the turning and the straight case::

    x' = x + v dt sinc(omega dt / 2) cos(theta + omega dt / 2)
    y' = y + v dt sinc(omega dt / 2) sin(theta + omega dt / 2)

with ``sinc(a) = sin(a) / a`` (1 at 0). This equals ``v/omega (sin(theta + omega dt) -
sin(theta))`` for omega != 0 and ``v dt cos(theta)`` at omega = 0.

Process noise (eq. 9) is white longitudinal acceleration ``v_a`` (m/s^2) and yaw
acceleration ``v_w`` (rad/s^2); they enter the state through ``G`` (eq. 11), so the
additive process covariance is ``Q = G cov(v) G^T`` (eq. 12).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from predictor.tracks import wrap_angle

FloatArray = NDArray[np.float64]

STATE_DIM = 5
X, Y, THETA, V, OMEGA = range(5)


def ctrv_transition(states: FloatArray, dt: float) -> FloatArray:
    """Propagate CTRV states (..., 5) by ``dt`` seconds without noise (eqs. 7-8).

    Works on any leading shape (vehicles, sigma points, samples); heading is wrapped.
    """
    s = np.asarray(states, dtype=np.float64)
    theta, v, omega = s[..., THETA], s[..., V], s[..., OMEGA]
    half = 0.5 * omega * dt
    dist = v * dt * np.sinc(half / np.pi)  # np.sinc(x) = sin(pi x) / (pi x)
    mid = theta + half
    out = s.copy()
    out[..., X] = s[..., X] + dist * np.cos(mid)
    out[..., Y] = s[..., Y] + dist * np.sin(mid)
    out[..., THETA] = wrap_angle(theta + omega * dt)
    return out


def ctrv_transition_noisy(states: FloatArray, dt: float, noise: FloatArray) -> FloatArray:
    """CTRV transition with process noise ``noise: (..., 2) [v_a m/s^2, v_w rad/s^2]`` (eq. 10)."""
    out = ctrv_transition(states, dt)
    s = np.asarray(states, dtype=np.float64)
    a, w = noise[..., 0], noise[..., 1]
    half_dt2 = 0.5 * dt * dt
    out[..., X] += half_dt2 * np.cos(s[..., THETA]) * a
    out[..., Y] += half_dt2 * np.sin(s[..., THETA]) * a
    out[..., THETA] = wrap_angle(out[..., THETA] + half_dt2 * w)
    out[..., V] += dt * a
    out[..., OMEGA] += dt * w
    return out


def noise_gain(theta: FloatArray, dt: float) -> FloatArray:
    """The noise gain ``G`` of eq. 11 for headings ``theta: (N,)``: (N, 5, 2)."""
    th = np.asarray(theta, dtype=np.float64)
    g = np.zeros((*th.shape, STATE_DIM, 2))
    half_dt2 = 0.5 * dt * dt
    g[..., X, 0] = half_dt2 * np.cos(th)
    g[..., Y, 0] = half_dt2 * np.sin(th)
    g[..., THETA, 1] = half_dt2
    g[..., V, 0] = dt
    g[..., OMEGA, 1] = dt
    return g


def process_covariance(
    theta: FloatArray, dt: float, accel_std: float, yaw_accel_std: float
) -> FloatArray:
    """``Q = G cov(v) G^T`` (eq. 12) for headings ``theta: (N,)``: (N, 5, 5).

    Args:
        theta: Heading of each vehicle, rad.
        dt: Time step, s.
        accel_std: Standard deviation of the longitudinal acceleration noise, m/s^2.
        yaw_accel_std: Standard deviation of the yaw acceleration noise, rad/s^2.
    """
    g = noise_gain(theta, dt)
    cov = np.array([accel_std**2, yaw_accel_std**2])
    q: FloatArray = np.einsum("nik,k,njk->nij", g, cov, g)
    return q
