"""Multi-vehicle tracker: batched CTRV UKFs, births, deaths, gaps, optional map aid.

:class:`Tracker` keeps every tracked vehicle in a slot of preallocated arrays and, at
each time step, predicts all of them and updates the measured ones with one
:class:`~predictor.ukf.BatchUKF` call each (no loop over vehicles). Capacity doubles when
full, so growing the number of vehicles does not reallocate every step.

Modes (interacting multiple models). ``FilterParams.modes`` lists CTRV process noises
``(accel_std m/s^2, yaw_accel_std rad/s^2)``. With one mode the tracker is the paper's
UKF (eqs. 3-12). With several it is an IMM (Blom and Bar-Shalom 1988) of CTRV UKFs that
differ only in process noise: a calm mode for cruising on a straight approach or
around the ring, and a manoeuvre mode for the yaw accelerations where a car turns into
or out of the ring. Each step mixes the modes' estimates by the Markov switching
probabilities ``mode_switch``, runs every mode's UKF (all vehicles and modes in one
batch), reweights the modes by their measurement likelihoods and outputs the moment
-matched mixture. Why: a single process noise cannot serve both. On the paper scenario
with the paper's noise, one mode tuned for the straights lets the estimate lag in the
turns and one tuned for the turns lets it wander on the straights (numbers in
``scripts/tune_ukf.py``, which chose the defaults).

Birth. A new track id is buffered until ``init_samples`` measurements have arrived; its
state is then fitted to them (:func:`initial_state`: speed and heading from the
least-squares velocity, yaw rate from the fitted path's curvature, each with the
covariance the fit implies) and the filter is run through the buffered measurements,
so it starts from data, not from a fixed guess. Until then the track has no estimate;
the replayed estimates of the buffered samples are left in :attr:`Tracker.backfill`.

Gaps. A track with no measurement at a step is predicted only; after ``max_missed``
seconds without a measurement it is dropped.

Map aid (beyond the paper). With a :class:`~predictor.roadmap.RoadMap`, each update also
uses two pseudo-measurements from the most plausible lane (the nearest centreline whose
direction is within ``lane_max_angle`` of the estimated heading): the lateral offset from
it, measured as 0 with std ``lane_std``, and the heading, measured as the lane's direction
with std ``lane_heading_std``. Four guards keep a wrong lane from doing harm:

- ambiguity: where an unrelated lane (not the same lane or one directly before or after
  it) is within ``lane_margin`` of the nearest one, as at the forks where a car stays on
  the ring or leaves it, no pseudo-measurement is made;
- gating: none either where the predicted offset or heading is more than ``lane_gate``
  innovation standard deviations from the lane;
- a plain shadow filter runs beside the map-aided one on the same measurements; where
  the map-aided position leaves the plain filter's confidence region (squared
  Mahalanobis distance above ``lane_consistency``) the plain estimate takes over and the
  map aid rests for ``lane_hold`` s (the car took another lane than the one chosen);
- the measured lateral offset from the chosen lane, smoothed over about a second, turns
  the map aid off (and hands over to the shadow filter) while it exceeds
  ``lane_bias_limit``: the car drives beside the centreline, or the map is shifted.

Evidence (``scripts/tune_ukf.py``, ``tests/test_tracker.py``): on the shipped scenarios the
map aid takes the causal average error from 0.33-0.34 m to 0.25-0.26 m; on a ring map
shifted by 0.5 to 4 m the error stays within 1.1 times the plain filter's.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from predictor.ctrv import STATE_DIM, ctrv_transition, process_covariance
from predictor.roadmap import RoadMap
from predictor.tracks import wrap_angle
from predictor.ukf import BatchUKF, MerweSigmaPoints, symmetrise
from predictor.validation import require_positive

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class FilterParams:
    """Noise and tuning of the tracker.

    Measurement noise defaults to the paper's eq. 14 (std 0.5 m on x and y, 0.5 rad on
    heading). Process noise (eq. 9) per mode and the mode switching were tuned on the
    project's scenarios by ``scripts/tune_ukf.py``.

    Attributes:
        xy_std: Position measurement std, m.
        heading_std: Heading measurement std, rad.
        modes: Process noise of each mode, ``(accel_std m/s^2, yaw_accel_std rad/s^2)``.
        mode_switch: Probability per second of leaving each mode (one per mode).
        mode_prior: Initial probability of each mode.
        alpha: Sigma point spread (eq. 3).
        beta: Sigma point prior (2 for Gaussians).
        kappa: Secondary sigma point scaling (paper: 0 or 3 - n).
        init_samples: Measurements used to initialise a track.
        max_missed: Seconds without a measurement before a track is dropped.
        lane_std: Std of the lateral-offset pseudo-measurement, m (map aid).
        lane_heading_std: Std of the lane-heading pseudo-measurement, rad (map aid).
        lane_gate: Gate of the pseudo-measurements, in innovation standard deviations.
        lane_max_angle: Largest heading difference to a lane that can be chosen, rad.
        lane_margin: A lane is ambiguous (no pseudo-measurement) when an unrelated lane
            is within this many metres of the nearest lane's distance.
        lane_consistency: Largest squared Mahalanobis distance (chi-square, 2 dof) of the
            map-aided position from the plain filter's before the plain one takes over.
        lane_hold: How long the map aid stays off after such a fallback, s.
        lane_bias_limit: The map aid is off while the measured lateral offset from the
            chosen lane, smoothed over about a second, exceeds this (m): the car drives
            beside the centreline (off its lane) or the map is shifted. It comes back
            below half of it.
    """

    xy_std: float = 0.5
    heading_std: float = 0.5
    modes: tuple[tuple[float, float], ...] = ((0.3, 0.05), (8.0, 0.1), (2.0, 2.0))
    mode_switch: tuple[float, ...] = (0.05, 0.2, 0.2)
    mode_prior: tuple[float, ...] = (0.4, 0.3, 0.3)
    alpha: float = 0.5
    beta: float = 2.0
    kappa: float = -2.0
    init_samples: int = 8
    max_missed: float = 1.0
    lane_std: float = 0.3
    lane_heading_std: float = 0.1
    lane_gate: float = 3.0
    lane_max_angle: float = 0.8
    lane_margin: float = 2.0
    lane_consistency: float = 9.21
    lane_hold: float = 1.5
    lane_bias_limit: float = 0.6

    def __post_init__(self) -> None:
        require_positive(self, "xy_std", "heading_std", "lane_std", "lane_heading_std",
                         "lane_gate", "max_missed", "lane_max_angle", "lane_margin",
                         "lane_consistency", "lane_hold", "lane_bias_limit")  # fmt: skip
        if not self.modes:
            raise ValueError("FilterParams.modes needs at least one (accel_std, yaw_accel_std)")
        for i, mode in enumerate(self.modes):
            if len(mode) != 2:
                raise ValueError(f"FilterParams.modes[{i}] must be (accel_std, yaw_accel_std)")
            if not all(isinstance(v, (int, float)) and np.isfinite(v) and v > 0 for v in mode):
                raise ValueError(
                    f"FilterParams.modes[{i}] must be two positive numbers, got {mode!r}"
                )
        m = len(self.modes)
        if len(self.mode_switch) != m or len(self.mode_prior) != m:
            raise ValueError(
                f"FilterParams.mode_switch and mode_prior need {m} entries, one per mode"
            )
        if any(not (0 <= r < 1e6) for r in self.mode_switch):
            raise ValueError(
                f"FilterParams.mode_switch must be rates >= 0 per second: {self.mode_switch}"
            )
        if any(pr < 0 for pr in self.mode_prior) or abs(sum(self.mode_prior) - 1) > 1e-9:
            raise ValueError(
                f"FilterParams.mode_prior must be probabilities summing to 1: {self.mode_prior}"
            )
        if not isinstance(self.init_samples, int) or self.init_samples < 3:
            raise ValueError(
                f"FilterParams.init_samples must be an int >= 3, got {self.init_samples!r}"
            )
        MerweSigmaPoints(STATE_DIM, self.alpha, self.beta, self.kappa)  # validates

    @classmethod
    def single(cls, accel_std: float, yaw_accel_std: float, **kwargs: Any) -> FilterParams:
        """The paper's filter: one CTRV UKF with the given process noise."""
        return cls(
            modes=((accel_std, yaw_accel_std),), mode_switch=(0.0,), mode_prior=(1.0,), **kwargs
        )

    def measurement_covariance(self) -> FloatArray:
        """R for ``[x, y, theta]`` (3, 3)."""
        return np.diag([self.xy_std**2, self.xy_std**2, self.heading_std**2])

    def switch_matrix(self, dt: float) -> FloatArray:
        """Markov matrix ``Pi[i, j]`` = P(mode j at k+1 | mode i at k) for a step of ``dt`` s."""
        m = len(self.modes)
        if m == 1:
            return np.ones((1, 1))
        pi = np.zeros((m, m))
        for i, rate in enumerate(self.mode_switch):
            leave = 1.0 - np.exp(-rate * dt)
            pi[i] = leave / (m - 1)
            pi[i, i] = 1.0 - leave
        return pi

    def process_covariances(self, theta: FloatArray, dt: float) -> FloatArray:
        """Q of every mode for headings ``theta: (N, M)``: (N, M, 5, 5)."""
        out = np.empty((*theta.shape, STATE_DIM, STATE_DIM))
        for j, (a, w) in enumerate(self.modes):
            out[:, j] = process_covariance(theta[:, j], dt, a, w)
        return out


#: The paper's filter (one CTRV UKF), with the single process noise that did best on the
#: project's scenarios in ``scripts/tune_ukf.py``.
PAPER_UKF = FilterParams.single(5.0, 1.5)


def _measure_xyh(sigmas: FloatArray) -> FloatArray:
    out: FloatArray = sigmas[..., :3].copy()
    return out


def initial_state(
    t: FloatArray, z: FloatArray, params: FilterParams
) -> tuple[FloatArray, FloatArray]:
    """Fit a CTRV state at the first sample time from a few measurements.

    Positions are fitted as quadratics in time by least squares; speed and heading come
    from the fitted velocity at ``t[0]``, the yaw rate from the fitted path's curvature
    (``(v_x a_y - v_y a_x) / v^2``); the covariance is that of the fit under the
    measurement noise, with floors so that the filter can move away from a poor fit.

    Args:
        t: (K,) sample times, s.
        z: (K, 3) measurements ``[x m, y m, theta rad]``.
        params: Noise settings.

    Returns:
        State (5,) and covariance (5, 5).
    """
    tau = t - t[0]
    design = np.column_stack([np.ones_like(tau), tau, tau**2])
    coef, *_ = np.linalg.lstsq(design, z[:, :2], rcond=None)
    pos, vel, acc = coef[0], coef[1], 2.0 * coef[2]
    cov_coef = params.xy_std**2 * np.linalg.inv(design.T @ design)
    speed = float(np.hypot(*vel))
    measured_heading = float(np.arctan2(np.mean(np.sin(z[:, 2])), np.mean(np.cos(z[:, 2]))))
    var_v = float(cov_coef[1, 1])
    if speed > 2.0 * np.sqrt(var_v):
        heading = float(np.arctan2(vel[1], vel[0]))
        var_heading = min(var_v / speed**2, params.heading_std**2 / len(t))
        yaw_rate = float((vel[0] * acc[1] - vel[1] * acc[0]) / speed**2)
        var_yaw = 4.0 * float(cov_coef[2, 2]) / speed**2
    else:  # standing or too slow to tell the direction from positions: trust the headings
        heading = measured_heading
        var_heading = params.heading_std**2 / len(t)
        yaw_rate, var_yaw = 0.0, 0.25
    yaw_rate = float(np.clip(yaw_rate, -1.0, 1.0))
    x0 = np.array([pos[0], pos[1], heading, speed, yaw_rate])
    p0 = np.diag(
        [
            max(float(cov_coef[0, 0]), 0.01),
            max(float(cov_coef[0, 0]), 0.01),
            max(var_heading, 0.01),
            max(var_v, 0.25),
            float(np.clip(var_yaw, 0.04, 1.0)),
        ]
    )
    return x0, p0


@dataclass
class _Pending:
    times: list[float] = field(default_factory=list)
    z: list[FloatArray] = field(default_factory=list)


@dataclass(frozen=True)
class Estimates:
    """The tracker's output at one time.

    Attributes:
        time: s.
        ids: Track ids with an estimate now, (M,).
        x: (M, 5) states ``[x m, y m, theta rad, v m/s, omega rad/s]``.
        P: (M, 5, 5) covariances.
        measured: (M,) whether the track had a measurement at this step.
        mode_probabilities: (M, modes) probability of each filter mode.
    """

    time: float
    ids: tuple[str, ...]
    x: FloatArray
    P: FloatArray
    measured: NDArray[np.bool_]
    mode_probabilities: FloatArray


class Tracker:
    """Track many vehicles with batched CTRV UKFs (one, or an IMM of several, per vehicle).

    Args:
        dt: Time step between calls of :meth:`step`, s.
        params: Noise and tuning.
        road: Optional road map for map-aided filtering.
        capacity: Initial number of slots (grows by doubling).
    """

    def __init__(
        self,
        dt: float,
        params: FilterParams | None = None,
        road: RoadMap | None = None,
        capacity: int = 16,
    ) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.dt = float(dt)
        self.params = params or FilterParams()
        self.road = road
        p = self.params
        self._points = MerweSigmaPoints(STATE_DIM, p.alpha, p.beta, p.kappa)
        self._ukf = BatchUKF(self._points, ctrv_transition, _measure_xyh, (2,), (2,))
        self._r = p.measurement_covariance()
        self._pi = p.switch_matrix(self.dt)
        self._m = len(p.modes)
        self._lane_table = _LaneTable(road) if road is not None else None
        # filter banks: 0 = the output filter (map-aided when there is a map),
        # 1 = the plain shadow filter that the map-aided one is checked against
        self._banks = 2 if road is not None else 1
        cap = max(1, capacity)
        self._x = np.zeros((self._banks, cap, self._m, STATE_DIM))
        self._p = np.tile(np.eye(STATE_DIM), (self._banks, cap, self._m, 1, 1))
        self._mu = np.full((self._banks, cap, self._m), 1.0 / self._m)
        self._active = np.zeros(cap, dtype=bool)
        self._last_seen = np.zeros(cap)
        self._map_hold = np.full(cap, -np.inf)  # map aid off until this time, s
        self._lat_bias = np.zeros(cap)  # smoothed measured offset from the chosen lane, m
        self._off_lane = np.zeros(cap, dtype=bool)  # the car drives beside its lane now
        self._last_lateral: tuple[FloatArray, BoolArray] = (np.zeros(0), np.zeros(0, dtype=bool))
        self._slot: dict[str, int] = {}
        self._id_of: list[str | None] = [None] * cap
        self._pending: dict[str, _Pending] = {}
        self._time: float | None = None
        #: How often the map-aided estimate was replaced by the plain one (map aid only).
        self.map_resets = 0
        #: track id -> (times, states, covariances) of the buffered samples a new track
        #: was initialised from (filtered after the fit; they use up to init_samples - 1
        #: later measurements, so they are not causal). Consumers pop them.
        self.backfill: dict[str, tuple[FloatArray, FloatArray, FloatArray]] = {}

    # ------------------------------------------------------------------ properties
    @property
    def capacity(self) -> int:
        """Number of slots currently allocated."""
        return int(self._x.shape[1])

    @property
    def track_ids(self) -> list[str]:
        """Ids of the initialised, live tracks."""
        return list(self._slot)

    @property
    def repairs(self) -> int:
        """How many covariances the UKF had to repair."""
        return self._ukf.repairs

    def state(self, track_id: str) -> tuple[FloatArray, FloatArray]:
        """Current combined state (5,) and covariance (5, 5) of ``track_id``."""
        s = self._slot[track_id]
        x, p = _combine(self._x[0, s : s + 1], self._p[0, s : s + 1], self._mu[0, s : s + 1])
        return x[0], p[0]

    def mode_probabilities(self, track_id: str) -> FloatArray:
        """Probability of each mode (M,) for ``track_id``."""
        out: FloatArray = self._mu[0, self._slot[track_id]].copy()
        return out

    # ------------------------------------------------------------------ stepping
    def step(self, time: float, ids: Sequence[str], z: FloatArray) -> Estimates:
        """Advance to ``time`` and take the measurements ``z: (M, 3)`` of tracks ``ids``.

        Every live track is predicted by ``dt``; measured ones are updated; tracks unseen
        for more than ``max_missed`` s are dropped; unknown ids start new tracks.

        Raises:
            ValueError: time does not advance by ``dt``, ids repeat, or z is not finite.
        """
        z = np.asarray(z, dtype=np.float64).reshape(-1, 3)
        if len(ids) != len(z):
            raise ValueError(f"{len(ids)} ids but {len(z)} measurements")
        if len(set(ids)) != len(ids):
            raise ValueError("a track id appears twice in one step")
        if not np.all(np.isfinite(z)):
            row = int(np.flatnonzero(~np.all(np.isfinite(z), axis=1))[0])
            raise ValueError(f"measurement of track {ids[row]!r} at t={time} s is not finite")
        if self._time is not None:
            gap = time - self._time
            if abs(gap - self.dt) > 1e-6 * max(1.0, self.dt):
                raise ValueError(
                    f"step() at t={time} s, {gap:.6g} s after the last, but dt is {self.dt} s"
                )
        self._time = float(time)
        active = np.flatnonzero(self._active)
        if active.size:
            b = self._banks
            xa, pa, mua = self._predict(
                self._x[:, active].reshape(b * active.size, self._m, STATE_DIM),
                self._p[:, active].reshape(b * active.size, self._m, STATE_DIM, STATE_DIM),
                self._mu[:, active].reshape(b * active.size, self._m),
            )
            self._x[:, active] = xa.reshape(b, active.size, self._m, STATE_DIM)
            self._p[:, active] = pa.reshape(b, active.size, self._m, STATE_DIM, STATE_DIM)
            self._mu[:, active] = mua.reshape(b, active.size, self._m)
        measured_slots, rows = [], []
        for row, tid in enumerate(ids):
            slot = self._slot.get(tid)
            if slot is None:
                self._buffer(tid, time, z[row])
            else:
                measured_slots.append(slot)
                rows.append(row)
        if measured_slots:
            sl = np.array(measured_slots)
            zs = z[np.array(rows)]
            allow = time >= self._map_hold[sl]
            for bank in range(self._banks):
                self._x[bank, sl], self._p[bank, sl], self._mu[bank, sl] = self._update(
                    self._x[bank, sl], self._p[bank, sl], self._mu[bank, sl], zs,
                    allow if bank == 0 else None,
                )  # fmt: skip
            if self._banks == 2:
                self._check_against_plain(sl, time)
            self._last_seen[sl] = time
        self._drop_stale(time)
        return self._estimates(time, set(measured_slots))

    # ------------------------------------------------------------------ IMM steps
    def _predict(
        self, x: FloatArray, p: FloatArray, mu: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Mix the modes (IMM interaction) and predict every mode: (n, M, ...) arrays."""
        n, m = mu.shape
        if m > 1:
            c = mu @ self._pi  # (n, M): predicted mode probabilities
            w = mu[:, :, None] * self._pi[None] / np.maximum(c[:, None, :], 1e-300)  # w[n, i, j]
            x0 = np.empty_like(x)
            p0 = np.empty_like(p)
            for j in range(m):
                x0[:, j], p0[:, j] = _mixture(x, p, w[:, :, j])
            x, p, mu = x0, p0, c
        q = self.params.process_covariances(x[:, :, 2], self.dt)
        xf, pf = self._ukf.predict(
            x.reshape(n * m, STATE_DIM), p.reshape(n * m, STATE_DIM, STATE_DIM), self.dt,
            q.reshape(n * m, STATE_DIM, STATE_DIM),
        )  # fmt: skip
        return xf.reshape(n, m, STATE_DIM), pf.reshape(n, m, STATE_DIM, STATE_DIM), mu

    def _update(
        self,
        x: FloatArray,
        p: FloatArray,
        mu: FloatArray,
        z: FloatArray,
        allow_map: BoolArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Update every mode with ``z: (n, 3)`` and reweight the modes by likelihood.

        ``allow_map`` (n,) selects the vehicles that get the lane pseudo-measurements; None
        means a plain update (also without a map).
        """
        n, m = mu.shape
        xf = x.reshape(n * m, STATE_DIM)
        pf = p.reshape(n * m, STATE_DIM, STATE_DIM)
        zf = np.repeat(z, m, axis=0)
        if self._lane_table is None or allow_map is None:
            xu, pu, y, s = self._ukf.update(xf, pf, zf, self._r)
        else:
            xu, pu, y, s = self._map_update(xf, pf, zf, np.repeat(allow_map, m))
        if m > 1:
            y3, s3 = y[:, :3], s[:, :3, :3]
            sol = np.linalg.solve(s3, y3[..., None])[..., 0]
            maha = np.einsum("ni,ni->n", y3, sol)
            _, logdet = np.linalg.slogdet(s3)
            loglik = (-0.5 * (maha + logdet)).reshape(n, m)
            loglik -= np.max(loglik, axis=1, keepdims=True)
            post = mu * np.exp(loglik)
            mu = post / np.sum(post, axis=1, keepdims=True)
            mu = np.maximum(mu, 1e-12)
            mu /= np.sum(mu, axis=1, keepdims=True)
        return xu.reshape(n, m, STATE_DIM), pu.reshape(n, m, STATE_DIM, STATE_DIM), mu

    def _check_against_plain(self, slots: NDArray[np.intp], time: float) -> None:
        """Fall back to the plain filter where the map-aided one has left its confidence region.

        The map-aided and the plain (shadow) estimates see the same measurements; while the
        map is right and the car keeps its lane they differ by about the plain filter's
        own error. Where the position difference, in the plain filter's position
        covariance, exceeds ``lane_consistency`` (chi-square, 2 dof) the car has taken
        another lane than the one chosen, left its lane, or the map is wrong: the output
        filter is reset to the plain one and the map aid stays off for ``lane_hold`` s.
        """
        xm, _ = _combine(self._x[0, slots], self._p[0, slots], self._mu[0, slots])
        xp, pp = _combine(self._x[1, slots], self._p[1, slots], self._mu[1, slots])
        d = xm[:, :2] - xp[:, :2]
        d2 = np.einsum("ni,ni->n", d, np.linalg.solve(pp[:, :2, :2], d[..., None])[..., 0])
        dh = wrap_angle(xm[:, 2] - xp[:, 2])
        limit = self.params.lane_consistency
        # the measured offset from the chosen lane, smoothed over about a second
        lat, seen = self._last_lateral
        upd = slots[seen]
        self._lat_bias[upd] = 0.8 * self._lat_bias[upd] + 0.2 * lat[seen]
        off_lane = np.abs(self._lat_bias[slots]) > self.params.lane_bias_limit
        self._off_lane[slots[off_lane]] = True
        back = np.abs(self._lat_bias[slots]) < 0.5 * self.params.lane_bias_limit
        self._off_lane[slots[back]] = False
        bad = slots[(d2 > limit) | (dh**2 > limit * pp[:, 2, 2]) | self._off_lane[slots]]
        if bad.size:
            self._x[0, bad] = self._x[1, bad]
            self._p[0, bad] = self._p[1, bad]
            self._mu[0, bad] = self._mu[1, bad]
            self._map_hold[bad] = time + self.params.lane_hold
            self.map_resets += int(bad.size)

    def _map_update(
        self, x: FloatArray, p: FloatArray, z: FloatArray, allow: BoolArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        prm = self.params
        assert self._lane_table is not None
        origin, tangent, lane_heading, found = self._lane_table.lookup(
            x[:, :2], x[:, 2], prm.lane_max_angle, prm.lane_margin
        )
        normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        m = len(self.params.modes)
        meas_lat = np.einsum("nj,nj->n", z[:, :2] - origin, normal).reshape(-1, m).mean(axis=1)
        lane_seen: BoolArray = np.all(found.reshape(-1, m), axis=1)
        self._last_lateral = (np.asarray(meas_lat, dtype=np.float64), lane_seen)
        found &= allow

        def hx(sigmas: FloatArray) -> FloatArray:
            rel = sigmas[..., :2] - origin[:, None, :]
            lateral = np.einsum("nsj,nj->ns", rel, normal)
            dh = wrap_angle(sigmas[..., 2] - lane_heading[:, None])
            out: FloatArray = np.concatenate(
                [sigmas[..., :3], lateral[..., None], dh[..., None]], axis=-1
            )
            return out

        n = len(x)
        r = np.zeros((n, 5, 5))
        r[:, :3, :3] = self._r
        r[:, 3, 3] = prm.lane_std**2
        r[:, 4, 4] = prm.lane_heading_std**2
        # gate: the predicted pseudo-measurement against its innovation spread
        var_lat = np.einsum("ni,nij,nj->n", normal, p[:, :2, :2], normal) + prm.lane_std**2
        lat = np.einsum("nj,nj->n", x[:, :2] - origin, normal)
        dh = wrap_angle(x[:, 2] - lane_heading)
        var_h = p[:, 2, 2] + prm.lane_heading_std**2
        use = found & (lat**2 <= prm.lane_gate**2 * var_lat) & (dh**2 <= prm.lane_gate**2 * var_h)
        r[~use, 3, 3] = 1e12
        r[~use, 4, 4] = 1e12
        zz = np.column_stack([z, np.zeros(n), np.zeros(n)])
        ukf = BatchUKF(self._points, ctrv_transition, hx, x_angles=(2,), z_angles=(2, 4))
        out = ukf.update(x, p, zz, r)
        self._ukf.repairs += ukf.repairs
        return out

    # ------------------------------------------------------------------ births and deaths
    def _buffer(self, tid: str, time: float, z: FloatArray) -> None:
        pend = self._pending.setdefault(tid, _Pending())
        if pend.times and abs(time - pend.times[-1] - self.dt) > 1e-6 * max(1.0, self.dt):
            pend.times.clear()  # a gap before initialisation: start the buffer again
            pend.z.clear()
        pend.times.append(time)
        pend.z.append(z.copy())
        if len(pend.times) < self.params.init_samples:
            return
        del self._pending[tid]
        t = np.array(pend.times)
        zs = np.array(pend.z)
        x0, p0 = initial_state(t, zs, self.params)
        slot = self._free_slot()
        for bank in range(self._banks):
            allow = np.ones(1, dtype=bool) if bank == 0 and self._banks == 2 else None
            xs = np.tile(x0, (1, self._m, 1))
            ps = np.tile(p0, (1, self._m, 1, 1))
            mu = np.array([self.params.mode_prior], dtype=np.float64)
            hist_x, hist_p = [], []
            for k in range(len(t)):
                if k:
                    xs, ps, mu = self._predict(xs, ps, mu)
                xs, ps, mu = self._update(xs, ps, mu, zs[k : k + 1], allow)
                xc, pc = _combine(xs, ps, mu)
                hist_x.append(xc[0])
                hist_p.append(pc[0])
            self._x[bank, slot], self._p[bank, slot], self._mu[bank, slot] = xs[0], ps[0], mu[0]
            if bank == 0:
                self.backfill[tid] = (t, np.array(hist_x), np.array(hist_p))
        self._active[slot] = True
        self._last_seen[slot] = time
        self._map_hold[slot] = -np.inf
        self._lat_bias[slot] = 0.0
        self._off_lane[slot] = False
        self._slot[tid] = slot
        self._id_of[slot] = tid
        if self._banks == 2:
            self._check_against_plain(np.array([slot]), time)

    def _free_slot(self) -> int:
        free = np.flatnonzero(~self._active)
        if free.size:
            return int(free[0])
        cap = self.capacity
        self._x = np.concatenate([self._x, np.zeros_like(self._x)], axis=1)
        eye = np.tile(np.eye(STATE_DIM), (self._banks, cap, self._m, 1, 1))
        self._p = np.concatenate([self._p, eye], axis=1)
        self._mu = np.concatenate([self._mu, np.full_like(self._mu, 1.0 / self._m)], axis=1)
        self._active = np.concatenate([self._active, np.zeros(cap, dtype=bool)])
        self._last_seen = np.concatenate([self._last_seen, np.zeros(cap)])
        self._map_hold = np.concatenate([self._map_hold, np.full(cap, -np.inf)])
        self._lat_bias = np.concatenate([self._lat_bias, np.zeros(cap)])
        self._off_lane = np.concatenate([self._off_lane, np.zeros(cap, dtype=bool)])
        self._id_of.extend([None] * cap)
        return cap

    def end_track(self, track_id: str) -> None:
        """Forget ``track_id`` now (e.g. it left the sensor range for good)."""
        self._pending.pop(track_id, None)
        slot = self._slot.pop(track_id, None)
        if slot is not None:
            self._active[slot] = False
            self._id_of[slot] = None

    def _drop_stale(self, time: float) -> None:
        limit = self.params.max_missed + 1e-9
        for slot in np.flatnonzero(self._active & (time - self._last_seen > limit)):
            tid = self._id_of[slot]
            if tid is not None:
                self.end_track(tid)
        for tid in [t for t, pend in self._pending.items() if time - pend.times[-1] > limit]:
            del self._pending[tid]

    def _estimates(self, time: float, measured: set[int]) -> Estimates:
        slots = [self._slot[t] for t in self._slot]
        idx = np.array(slots, dtype=np.intp)
        x, p = _combine(self._x[0, idx], self._p[0, idx], self._mu[0, idx])
        return Estimates(
            time=time,
            ids=tuple(self._slot),
            x=x,
            P=p,
            measured=np.array([s in measured for s in slots], dtype=bool),
            mode_probabilities=self._mu[0, idx].copy(),
        )


def _mixture(x: FloatArray, p: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Moment-matched mixture of ``x: (n, M, 5)``, ``p: (n, M, 5, 5)`` with weights ``w: (n, M)``.

    The heading is averaged as an angle: offsets from the first component, wrapped.
    """
    ref = x[:, :1, :]
    d = x - ref
    d[..., 2] = wrap_angle(d[..., 2])
    mean_d = np.einsum("nm,nmd->nd", w, d)
    mean = ref[:, 0] + mean_d
    mean[:, 2] = wrap_angle(mean[:, 2])
    spread = d - mean_d[:, None, :]
    cov = np.einsum("nm,nmij->nij", w, p) + np.einsum("nm,nmi,nmj->nij", w, spread, spread)
    return mean, symmetrise(cov)


def _combine(x: FloatArray, p: FloatArray, mu: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The IMM output: the mixture of the modes with their probabilities."""
    if x.shape[1] == 1:
        return x[:, 0].copy(), p[:, 0].copy()
    return _mixture(x, p, mu)


class _LaneTable:
    """All lane segments of a map in arrays, for the most-plausible-lane lookup.

    A lookup is ambiguous where two lanes that are not one after the other (a fork at
    the ring: stay on it or leave it; two lanes side by side) are both about as near
    as the nearest: there the map cannot tell which lane the car follows, and the
    pseudo-measurements are skipped.
    """

    def __init__(self, road: RoadMap) -> None:
        starts, ends, owner = [], [], []
        lane_ids = list(road.lanes)
        for li, lane in enumerate(road.lanes.values()):
            starts.append(lane.shape[:-1])
            ends.append(lane.shape[1:])
            owner.append(np.full(len(lane.shape) - 1, li))
        start = np.concatenate(starts)
        seg = np.concatenate(ends) - start
        length = np.hypot(seg[:, 0], seg[:, 1])
        keep = length > 1e-6
        self.start, seg, self.length = start[keep], seg[keep], length[keep]
        self.owner = np.concatenate(owner)[keep]
        self.tangent = seg / self.length[:, None]
        self.heading = np.arctan2(self.tangent[:, 1], self.tangent[:, 0])
        # lanes related to each other: the same lane, or one directly after the other
        index = {lid: i for i, lid in enumerate(lane_ids)}
        related = np.eye(len(lane_ids), dtype=bool)
        for conn in road.connections:
            chain = [conn.from_lane, *conn.via, conn.to_lane]
            for a, b in itertools.pairwise(chain):
                if a in index and b in index:
                    related[index[a], index[b]] = related[index[b], index[a]] = True
        self.related = related
        self.n_lanes = len(lane_ids)

    def lookup(
        self, xy: FloatArray, heading: FloatArray, max_angle: float, margin: float = 1.0
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
        """For each point, the nearest segment whose direction is within ``max_angle``.

        Returns the foot point (N, 2), the unit tangent (N, 2), the lane heading (N,)
        and whether an unambiguous lane was found (N,): no unrelated lane within
        ``margin`` m of the nearest distance.
        """
        rel = xy[:, None, :] - self.start[None, :, :]
        t = np.clip(np.einsum("nsj,sj->ns", rel, self.tangent), 0.0, self.length[None, :])
        foot = self.start[None] + t[..., None] * self.tangent[None]
        dist2 = np.sum((xy[:, None, :] - foot) ** 2, axis=2)
        dh = np.abs(wrap_angle(heading[:, None] - self.heading[None, :]))
        dist2 = np.where(dh <= max_angle, dist2, np.inf)
        best = np.argmin(dist2, axis=1)
        n = np.arange(len(xy))
        found = np.isfinite(dist2[n, best])
        lane_dist_t = np.full((self.n_lanes, len(xy)), np.inf)  # lanes first, for ufunc.at
        np.minimum.at(lane_dist_t, self.owner, np.sqrt(dist2).T)
        lane_dist = lane_dist_t.T
        best_lane = self.owner[best]
        unrelated = ~self.related[best_lane]  # (N, lanes)
        rival = np.min(np.where(unrelated, lane_dist, np.inf), axis=1)
        clear = rival > np.sqrt(dist2[n, best]) + margin
        return foot[n, best], self.tangent[best], self.heading[best], found & clear
