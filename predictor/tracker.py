"""Multi-vehicle tracker: batched CTRV UKFs, births, deaths, gaps, optional map aid.

:class:`Tracker` keeps every tracked vehicle in a slot of preallocated arrays and, at
each time step, predicts all of them and updates the measured ones in one call of a
compiled kernel (see Speed below), with the numerics of :class:`~predictor.ukf.BatchUKF`.
Capacity doubles when full, so growing the number of vehicles does not reallocate every
step.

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

Speed. The per-frame work (IMM mixing, CTRV sigma-point prediction with each mode's
process noise, the plain and the map-aided updates with the lane lookup over the map's
segments, the mode reweighting, the guards against the plain filter, the combined
estimates) is one numba-compiled kernel call per frame for all slots (:func:`_frame`);
births replay their buffered measurements through the same kernel on their one slot.
Why numba: the numpy version (one :class:`~predictor.ukf.BatchUKF` call per step and
bank) was dominated by the per-call overhead of many small array operations on
(N, 3, 5, 5) arrays, about 34 us per car per frame at 50 cars plus about 0.3 ms per
frame whatever the number of cars; compiled loops over the slots do the same arithmetic
without that overhead, in one implementation (no numpy copy to keep in step), typed for
mypy through :func:`predictor._jit.njit`. The kernels follow ``predictor/ukf.py`` and
``predictor/ctrv.py`` operation by operation (sigma points from the upper Cholesky
factor, circular means, wrapped residuals, symmetrisation, the eigenvalue-clipping
repair, :class:`~predictor.ukf.FilterDivergedError`); ``tests/test_tracker.py`` checks
them against the numpy tracker's stored outputs to 1e-9 (they agree to about 1e-11).

Numbers (``scripts/bench_ukf.py``, us per car per frame at N = 1, 10, 50, 200 cars, on a
shared 2-core machine, so +-30 %): the numpy tracker took 663, 90, 35, 33 without a map
and 1549, 267, 123, 147 with the paper scenario's map; these kernels take about 40, 15,
12, 12 without and 55, 25, 28, 28 with it. The cost per car is flat from 50 to 200 cars.
The per-car cost is the arithmetic itself now (with a map, 2 banks x 3 modes of 11-point
UKFs and 3 lane lookups over the map's segments per car and frame); the fixed cost of a
frame is about 20 us of Python bookkeeping around the one kernel call. The first call
compiles the kernels (15-35 s); numba caches them on disk, so later processes do not.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from predictor._jit import njit
from predictor.ctrv import STATE_DIM, ctrv_transition, process_covariance
from predictor.roadmap import RoadMap
from predictor.ukf import BatchUKF, FilterDivergedError, MerweSigmaPoints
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
        points = MerweSigmaPoints(STATE_DIM, p.alpha, p.beta, p.kappa)
        self._wm, self._wc = points.weights()
        self._r = p.measurement_covariance()
        self._pi = p.switch_matrix(self.dt)
        self._modes = np.array(p.modes, dtype=np.float64).reshape(-1, 2)
        self._m = len(p.modes)
        cfg = np.zeros(_CFG_SIZE)
        cfg[_DT] = self.dt
        cfg[_SCALE] = points.n + points.lambda_
        cfg[_MIN_EIG] = BatchUKF(points, ctrv_transition, _measure_xyh).min_eigenvalue
        cfg[_LANE_VAR] = p.lane_std**2
        cfg[_LANE_H_VAR] = p.lane_heading_std**2
        cfg[_GATE2] = p.lane_gate**2
        cfg[_MAX_ANGLE] = p.lane_max_angle
        cfg[_COS_MAX] = np.cos(p.lane_max_angle) if p.lane_max_angle < np.pi else -2.0
        cfg[_MARGIN] = p.lane_margin
        cfg[_CONSISTENCY] = p.lane_consistency
        cfg[_HOLD] = p.lane_hold
        cfg[_BIAS_LIMIT] = p.lane_bias_limit
        self._cfg = cfg
        self._lanes = _LaneTable(road)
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
        self._info = np.zeros(_INFO_SIZE, dtype=np.int64)  # repairs, map resets, error row
        self._slot: dict[str, int] = {}
        self._id_of: list[str | None] = [None] * cap
        self._pending: dict[str, _Pending] = {}
        self._time: float | None = None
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
        return int(self._info[_REPAIRS])

    @property
    def map_resets(self) -> int:
        """How often the map-aided estimate was replaced by the plain one (map aid only)."""
        return int(self._info[_RESETS])

    def state(self, track_id: str) -> tuple[FloatArray, FloatArray]:
        """Current combined state (5,) and covariance (5, 5) of ``track_id``."""
        one = np.array([self._slot[track_id]], dtype=np.intp)
        x, p, _, _ = self._run(_NONE, _NONE, _NO_Z, self._time or 0.0, False, one)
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
            FilterDivergedError: a state or covariance became NaN or inf.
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
        # the tracks live before this step are predicted; births replay on their own
        # slots (free now, so not among them) and leave the others alone, so doing them
        # before the batch gives the same answers as after it
        pred = np.flatnonzero(self._active)
        measured_slots, rows = [], []
        slot_of = self._slot
        for row, tid in enumerate(ids):
            slot = slot_of.get(tid)
            if slot is None:
                self._buffer(tid, time, z[row])
            else:
                measured_slots.append(slot)
                rows.append(row)
        meas = np.array(measured_slots, dtype=np.intp)
        self._last_seen[meas] = time
        self._drop_stale(time)
        est = np.array(list(self._slot.values()), dtype=np.intp)
        x, p, mu, measured = self._run(pred, meas, z[rows], time, True, est)
        return Estimates(time, tuple(self._slot), x, p, measured, mu)

    def _run(
        self,
        pred: NDArray[np.intp],
        meas: NDArray[np.intp],
        z: FloatArray,
        time: float,
        check: bool,
        est: NDArray[np.intp],
        allow: BoolArray | None = None,
        lateral: tuple[FloatArray, BoolArray] | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
        """Run :func:`_frame` on the given slots; the estimates of ``est``.

        Predicts ``pred``, updates ``meas`` with ``z: (len(meas), 3)`` (map aid where
        ``allow``, default: where the map aid is not on hold), checks them against the
        plain filter if ``check``. ``lateral`` (two (len(meas),) arrays) receives the
        measured lateral offsets (m) from the chosen lanes and whether one was found.

        Returns:
            States (E, 5), covariances (E, 5, 5), mode probabilities (E, M) and whether
            each was measured (E,), for the E slots ``est``.
        """
        if allow is None:
            allow = self._map_hold[meas] <= time
        n = len(est)
        out_x = np.empty((n, STATE_DIM))
        out_p = np.empty((n, STATE_DIM, STATE_DIM))
        out_mu = np.empty((n, self._m))
        measured = np.empty(n, dtype=bool)
        lat = np.zeros(len(meas)) if lateral is None else lateral[0]
        seen = np.zeros(len(meas), dtype=bool) if lateral is None else lateral[1]
        lanes = self._lanes
        code = _frame(
            self._x, self._p, self._mu, pred, meas, z, allow, time, check, est,
            out_x, out_p, out_mu, measured, lat, seen, self._lat_bias, self._off_lane,
            self._map_hold, self._cfg, self._wm, self._wc, self._pi, self._modes, self._r,
            lanes.seg, lanes.owner, lanes.related, self._info,
        )  # fmt: skip
        if code != _OK:
            # the row as the batched predict (banks x slots x modes) or update (slots x
            # modes of one bank) would name it
            phase, bank, pos, mode = (int(v) for v in self._info[_ERR_PHASE : _ERR_MODE + 1])
            row = ((bank * len(pred) if phase == 0 else 0) + pos) * self._m + mode
            raise FilterDivergedError([row], _ERRORS[code])
        return out_x, out_p, out_mu, measured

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
        self._x[:, slot] = x0
        self._p[:, slot] = p0
        self._mu[:, slot] = self.params.mode_prior
        self._map_hold[slot] = -np.inf
        self._lat_bias[slot] = 0.0
        self._off_lane[slot] = False
        # replay the buffered measurements through the same kernel, on this slot only
        one = np.array([slot], dtype=np.intp)
        allow = np.ones(1, dtype=bool)
        lateral = (np.zeros(1), np.zeros(1, dtype=bool))
        hist_x = np.empty((len(t), STATE_DIM))
        hist_p = np.empty((len(t), STATE_DIM, STATE_DIM))
        for k in range(len(t)):
            xk, pk, _, _ = self._run(one if k else _NONE, one, zs[k : k + 1], time, False, one,
                                     allow, lateral)  # fmt: skip
            hist_x[k], hist_p[k] = xk[0], pk[0]
        self.backfill[tid] = (t, hist_x, hist_p)
        self._active[slot] = True
        self._last_seen[slot] = time
        self._slot[tid] = slot
        self._id_of[slot] = tid
        if self._banks == 2:
            _check_slots(self._x, self._p, self._mu, one, *lateral, time, self._lat_bias,
                         self._off_lane, self._map_hold, self._cfg, self._info)  # fmt: skip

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


_NONE = np.zeros(0, dtype=np.intp)
_NO_Z = np.zeros((0, 3))


class _LaneTable:
    """All lane segments of a map in flat arrays, for the kernels' most-plausible-lane lookup.

    A lookup is ambiguous where two lanes that are not one after the other (a fork at
    the ring: stay on it or leave it; two lanes side by side) are both about as near
    as the nearest: there the map cannot tell which lane the car follows, and the
    pseudo-measurements are skipped.

    Attributes:
        seg: (S, 6) segments ``[start x m, start y m, unit tangent x, unit tangent y,
            length m, heading rad]`` (no map: none).
        owner: (S,) lane index of each segment.
        related: (L, L) whether two lanes are the same or one directly after the other.
    """

    def __init__(self, road: RoadMap | None) -> None:
        if road is None:
            self.seg = np.zeros((0, 6))
            self.owner = np.zeros(0, dtype=np.int64)
            self.related = np.ones((1, 1), dtype=bool)
            return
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
        start, seg, length = start[keep], seg[keep], length[keep]
        tangent = seg / length[:, None]
        heading = np.arctan2(tangent[:, 1], tangent[:, 0])
        self.seg = np.ascontiguousarray(np.column_stack([start, tangent, length, heading]))
        self.owner = np.concatenate(owner)[keep].astype(np.int64)
        # lanes related to each other: the same lane, or one directly after the other
        index = {lid: i for i, lid in enumerate(lane_ids)}
        related = np.eye(len(lane_ids), dtype=bool)
        for conn in road.connections:
            chain = [conn.from_lane, *conn.via, conn.to_lane]
            for a, b in itertools.pairwise(chain):
                if a in index and b in index:
                    related[index[a], index[b]] = related[index[b], index[a]] = True
        self.related = related


# ---------------------------------------------------------------------- compiled kernels
# One implementation of the per-frame work, compiled by numba (see the module docstring).
# Shapes: B banks, C slots, M modes, n = 5 state components, 2n + 1 = 11 sigma points.
# The numerics follow predictor/ukf.py (BatchUKF) and predictor/ctrv.py step by step.

_N = STATE_DIM
_EPS = float(np.finfo(np.float64).eps)
# _frame's return codes: what went wrong, as FilterDivergedError says it
_OK, _COV_NOT_FINITE, _PRIOR_NOT_FINITE, _POST_NOT_FINITE, _NOT_POS_DEF = range(5)
_ERRORS = {
    _COV_NOT_FINITE: "covariance is not finite",
    _PRIOR_NOT_FINITE: "predicted state is not finite",
    _POST_NOT_FINITE: "updated state is not finite",
    _NOT_POS_DEF: "covariance is not positive definite after the repair",
}
# indices into the float settings vector ``cfg`` handed to the kernels
(_DT, _SCALE, _MIN_EIG, _LANE_VAR, _LANE_H_VAR, _GATE2, _MAX_ANGLE, _COS_MAX, _MARGIN,
 _CONSISTENCY, _HOLD, _BIAS_LIMIT, _CFG_SIZE) = range(13)  # fmt: skip
# the info vector the kernels count into: covariance repairs, map resets, failing row
_REPAIRS, _RESETS, _ERR_PHASE, _ERR_BANK, _ERR_POS, _ERR_MODE, _INFO_SIZE = range(7)


@njit
def _wrap(a: float) -> float:
    """:func:`predictor.tracks.wrap_angle` of one angle (rad), bit for bit."""
    if -np.pi < a <= np.pi:
        return a
    w = (a + np.pi) % (2.0 * np.pi) - np.pi
    if w <= -np.pi:
        w += 2.0 * np.pi
    return w


@njit
def _cholesky(a: FloatArray, lower: FloatArray) -> bool:
    """Lower Cholesky factor of ``a: (d, d)`` into ``lower``; False if not positive definite."""
    d = a.shape[0]
    for j in range(d):
        s = a[j, j]
        for k in range(j):
            s -= lower[j, k] * lower[j, k]
        if not s > 0.0:
            return False
        root = np.sqrt(s)
        lower[j, j] = root
        for i in range(j + 1, d):
            t = a[i, j]
            for k in range(j):
                t -= lower[i, k] * lower[j, k]
            lower[i, j] = t / root
        for i in range(j):
            lower[i, j] = 0.0
    return True


@njit
def _sigma_points(
    x: FloatArray, p: FloatArray, cfg: FloatArray, a: FloatArray, lower: FloatArray,
    sig: FloatArray, info: NDArray[np.int64],
) -> int:  # fmt: skip
    """Merwe sigma points (11, 5) of ``x: (5,)``, ``p: (5, 5)`` into ``sig``.

    ``x``, ``x +- rows of U`` with ``U^T U = (n + lambda) P`` symmetrised; a factor that
    fails is repaired by clipping the eigenvalues (counted in ``info``). Returns a code.
    """
    scale = cfg[_SCALE]
    for i in range(_N):
        for j in range(_N):
            a[i, j] = 0.5 * (scale * p[i, j] + scale * p[j, i])
            if not np.isfinite(a[i, j]):
                return _COV_NOT_FINITE
    if not _cholesky(a, lower):
        w, v = np.linalg.eigh(a.copy())
        floor = cfg[_MIN_EIG] * max(1.0, np.max(np.abs(w)))
        clipped = np.maximum(w, floor)
        fixed = np.zeros((_N, _N))
        for i in range(_N):
            for j in range(_N):
                for k in range(_N):
                    fixed[i, j] += v[i, k] * clipped[k] * v[j, k]
        for i in range(_N):
            for j in range(_N):
                a[i, j] = 0.5 * (fixed[i, j] + fixed[j, i])
        if not _cholesky(a, lower):
            return _NOT_POS_DEF
        info[_REPAIRS] += 1
    for k in range(_N):
        sig[0, k] = x[k]
    for i in range(_N):  # row i of U = L^T is column i of L
        for k in range(_N):
            sig[1 + i, k] = x[k] + lower[k, i]
            sig[1 + _N + i, k] = x[k] - lower[k, i]
    return _OK


@njit
def _ctrv(sig: FloatArray, dt: float) -> None:
    """:func:`predictor.ctrv.ctrv_transition` of every row of ``sig: (S, 5)``, in place."""
    for s in range(sig.shape[0]):
        theta, v, omega = sig[s, 2], sig[s, 3], sig[s, 4]
        half = 0.5 * omega * dt
        y = np.pi * (half / np.pi)  # np.sinc(half / pi), as numpy computes it
        if y == 0.0:
            y = _EPS
        dist = v * dt * (np.sin(y) / y)
        mid = theta + half
        sig[s, 0] += dist * np.cos(mid)
        sig[s, 1] += dist * np.sin(mid)
        sig[s, 2] = _wrap(theta + omega * dt)


@njit
def _circular_mean(sig: FloatArray, wm: FloatArray, k: int) -> float:
    """Weighted circular mean (rad) of column ``k`` of ``sig: (S, d)``."""
    ss = 0.0
    cc = 0.0
    for s in range(sig.shape[0]):
        a = sig[s, k]
        ss += wm[s] * np.sin(a)
        cc += wm[s] * np.cos(a)
    return float(np.arctan2(ss, cc))


@njit
def _unscented(
    sig: FloatArray, wm: FloatArray, wc: FloatArray, noise: FloatArray, angle2: int,
    mean: FloatArray, cov: FloatArray, dev: FloatArray,
) -> None:  # fmt: skip
    """Weighted mean ``(d,)`` and covariance ``(d, d)`` (+ ``noise``) of ``sig: (S, d)``.

    Component 2, and component ``angle2`` when it is >= 0, are angles: circular mean and
    wrapped deviations.
    """
    ns, d = sig.shape
    for k in range(d):
        mean[k] = 0.0
    for s in range(ns):
        for k in range(d):
            mean[k] += wm[s] * sig[s, k]
    mean[2] = _circular_mean(sig, wm, 2)
    if angle2 >= 0:
        mean[angle2] = _circular_mean(sig, wm, angle2)
    for s in range(ns):
        for k in range(d):
            dev[s, k] = sig[s, k] - mean[k]
        dev[s, 2] = _wrap(dev[s, 2])
        if angle2 >= 0:
            dev[s, angle2] = _wrap(dev[s, angle2])
    for i in range(d):
        for j in range(d):
            cov[i, j] = 0.0
    for s in range(ns):  # the sums over s in the same order as numpy's einsum
        ws = wc[s]
        for i in range(d):
            wi = ws * dev[s, i]
            for j in range(i, d):
                cov[i, j] += wi * dev[s, j]
    for i in range(d):
        for j in range(i, d):
            c = cov[i, j]
            cov[i, j] = c + noise[i, j]
            cov[j, i] = c + noise[j, i]
    for i in range(d):
        for j in range(i + 1, d):
            c = 0.5 * (cov[i, j] + cov[j, i])
            cov[i, j] = c
            cov[j, i] = c


@njit
def _process_covariance(theta: float, dt: float, accel_std: float, yaw_std: float,
                        q: FloatArray, g: FloatArray) -> None:  # fmt: skip
    """:func:`predictor.ctrv.process_covariance` for one heading, into ``q: (5, 5)``."""
    half_dt2 = 0.5 * dt * dt
    g[:] = 0.0
    g[0, 0] = half_dt2 * np.cos(theta)
    g[1, 0] = half_dt2 * np.sin(theta)
    g[2, 1] = half_dt2
    g[3, 0] = dt
    g[4, 1] = dt
    va = accel_std**2
    vw = yaw_std**2
    for i in range(_N):
        for j in range(_N):
            q[i, j] = g[i, 0] * va * g[j, 0] + g[i, 1] * vw * g[j, 1]


@njit
def _mixture(
    x: FloatArray, p: FloatArray, w: FloatArray, out_x: FloatArray, out_p: FloatArray,
    d: FloatArray,
) -> None:  # fmt: skip
    """Moment-matched mixture of ``x: (M, 5)``, ``p: (M, 5, 5)`` with weights ``w: (M,)``.

    The heading is averaged as an angle: offsets from the first component, wrapped.
    """
    m = x.shape[0]
    for i in range(m):
        for k in range(_N):
            d[i, k] = x[i, k] - x[0, k]
        d[i, 2] = _wrap(d[i, 2])
    for k in range(_N):
        acc = 0.0
        for i in range(m):
            acc += w[i] * d[i, k]
        out_x[k] = acc  # the mean offset for now
    for i in range(_N):
        for j in range(_N):
            a = 0.0
            b = 0.0
            for c in range(m):
                a += w[c] * p[c, i, j]
                b += w[c] * (d[c, i] - out_x[i]) * (d[c, j] - out_x[j])
            out_p[i, j] = a + b
    for i in range(_N):
        for j in range(i + 1, _N):
            c2 = 0.5 * (out_p[i, j] + out_p[j, i])
            out_p[i, j] = c2
            out_p[j, i] = c2
    for k in range(_N):
        out_x[k] = x[0, k] + out_x[k]
    out_x[2] = _wrap(out_x[2])


@njit
def _combine(
    x: FloatArray, p: FloatArray, mu: FloatArray, out_x: FloatArray, out_p: FloatArray,
    d: FloatArray,
) -> None:  # fmt: skip
    """The IMM output: the mixture of the modes ``x: (M, 5)`` with probabilities ``mu``."""
    if x.shape[0] == 1:
        out_x[:] = x[0]
        out_p[:, :] = p[0]
    else:
        _mixture(x, p, mu, out_x, out_p, d)


@njit
def _lu_solve(
    a: FloatArray, b: FloatArray, d: int, lu: FloatArray, piv: NDArray[np.int64]
) -> float:
    """Solve ``a[:d, :d] X = b[:d, :]`` in place of ``b``; returns ``log |det a[:d, :d]|``.

    LU with partial pivoting, as LAPACK's ``gesv`` (numpy's ``solve``) does it.
    """
    for i in range(d):
        for j in range(d):
            lu[i, j] = a[i, j]
    logdet = 0.0
    for k in range(d):
        big = k
        for i in range(k + 1, d):
            if abs(lu[i, k]) > abs(lu[big, k]):
                big = i
        piv[k] = big
        if big != k:
            for j in range(d):
                lu[k, j], lu[big, j] = lu[big, j], lu[k, j]
            for j in range(b.shape[1]):
                b[k, j], b[big, j] = b[big, j], b[k, j]
        logdet += np.log(abs(lu[k, k]))
        for i in range(k + 1, d):
            f = lu[i, k] / lu[k, k]
            lu[i, k] = f
            for j in range(k + 1, d):
                lu[i, j] -= f * lu[k, j]
            for j in range(b.shape[1]):
                b[i, j] -= f * b[k, j]
    for k in range(d - 1, -1, -1):
        for j in range(b.shape[1]):
            t = b[k, j]
            for i in range(k + 1, d):
                t -= lu[k, i] * b[i, j]
            b[k, j] = t / lu[k, k]
    return logdet


@njit
def _lookup(
    px: float, py: float, heading: float, cfg: FloatArray, seg: FloatArray,
    owner: NDArray[np.int64], related: BoolArray, lane_d2: FloatArray, out: FloatArray,
) -> bool:  # fmt: skip
    """The most plausible lane segment for a position (m) and heading (rad).

    The nearest segment of ``seg: (S, 6) [start x, start y, tangent x, tangent y, length,
    heading]`` whose direction is within ``max_angle`` of ``heading``. Writes the foot
    point, the unit tangent and the lane heading into ``out: (5,)``; returns whether an
    unambiguous lane was found (no unrelated lane within ``margin`` of the nearest).
    Where no segment is within ``max_angle``, ``out`` is that of segment 0 (as numpy's
    argmin of all-inf distances gives).
    """
    max_angle = cfg[_MAX_ANGLE]
    cos_max = cfg[_COS_MAX]
    ch = np.cos(heading)
    sh = np.sin(heading)
    lane_d2[:] = np.inf
    best = -1
    best_d2 = np.inf
    for s in range(seg.shape[0]):
        tx = seg[s, 2]
        ty = seg[s, 3]
        c = ch * tx + sh * ty  # cos of the heading difference, to about 1e-15
        if c < cos_max - 1e-9:
            continue
        if c <= cos_max + 1e-9 and not abs(_wrap(heading - seg[s, 5])) <= max_angle:
            continue  # near the limit: the exact test decides
        t = (px - seg[s, 0]) * tx + (py - seg[s, 1]) * ty
        t = min(max(t, 0.0), seg[s, 4])
        fx = seg[s, 0] + t * tx
        fy = seg[s, 1] + t * ty
        d2 = (px - fx) ** 2 + (py - fy) ** 2
        if d2 < best_d2:
            best_d2 = d2
            best = s
        lane = owner[s]
        if d2 < lane_d2[lane]:
            lane_d2[lane] = d2
    found = best >= 0
    if not found:
        best = 0
    t = (px - seg[best, 0]) * seg[best, 2] + (py - seg[best, 1]) * seg[best, 3]
    t = min(max(t, 0.0), seg[best, 4])
    out[0] = seg[best, 0] + t * seg[best, 2]
    out[1] = seg[best, 1] + t * seg[best, 3]
    out[2] = seg[best, 2]
    out[3] = seg[best, 3]
    out[4] = seg[best, 5]
    if not found:
        return False
    rival = np.inf
    best_lane = owner[best]
    for lane in range(lane_d2.shape[0]):
        if not related[best_lane, lane] and lane_d2[lane] < rival:
            rival = lane_d2[lane]
    return bool(np.sqrt(rival) > np.sqrt(best_d2) + cfg[_MARGIN])


@njit
def _ukf_update(
    x: FloatArray, p: FloatArray, z: FloatArray, r: FloatArray, lane: FloatArray, dz: int,
    cfg: FloatArray, wm: FloatArray, wc: FloatArray, work: FloatArray,
    piv: NDArray[np.int64], info: NDArray[np.int64],
) -> tuple[int, float]:  # fmt: skip
    """UKF update of ``x: (5,)``, ``p: (5, 5)`` in place with ``z: (dz,)``, ``r: (dz, dz)``.

    ``dz`` is 3 (``[x, y, theta]``) or 5 (also the lateral offset from the lane through
    ``lane[:2]`` with unit tangent ``lane[2:4]``, and the heading relative to ``lane[4]``;
    components 2 and 4 are angles). Returns a code and the log likelihood of the first
    three innovation components (up to the constant), as the IMM reweighting uses it.
    """
    a = work[0, :_N, :_N]
    lower = work[1, :_N, :_N]
    sig = work[2, :11, :_N]
    hs = work[3, :11, :dz]
    dev = work[4, :11, :dz]
    dx = work[5, :11, :_N]
    s_mat = work[6, :dz, :dz]
    kt = work[7, :dz, :_N]  # K^T
    lu = work[8, :dz, :dz]
    vec = work[9]  # zp, y, x_post, S3^-1 y3
    zp = vec[0, :dz]
    y = vec[1, :dz]
    ks = work[10, :_N, :dz]
    code = _sigma_points(x, p, cfg, a, lower, sig, info)
    if code != _OK:
        return code, 0.0
    n0 = -lane[3]
    n1 = lane[2]
    for s in range(11):
        for k in range(3):
            hs[s, k] = sig[s, k]
        if dz == 5:
            hs[s, 3] = (sig[s, 0] - lane[0]) * n0 + (sig[s, 1] - lane[1]) * n1
            hs[s, 4] = _wrap(sig[s, 2] - lane[4])
    _unscented(hs, wm, wc, r, 4 if dz == 5 else -1, zp, s_mat, dev)
    for s in range(11):
        for k in range(_N):
            dx[s, k] = sig[s, k] - x[k]
        dx[s, 2] = _wrap(dx[s, 2])
    for i in range(dz):  # K^T = S^-1 Pzx  (S symmetric)
        for k in range(_N):
            acc = 0.0
            for s in range(11):
                acc += wc[s] * dx[s, k] * dev[s, i]
            kt[i, k] = acc
    _lu_solve(s_mat, kt, dz, lu, piv)
    for k in range(dz):
        y[k] = z[k] - zp[k]
    y[2] = _wrap(y[2])
    if dz == 5:
        y[4] = _wrap(y[4])
    # the likelihood of [x, y, theta]: S3^-1 y3 and log |det S3|
    sol = work[9, 3:6, :1]
    for k in range(3):
        sol[k, 0] = y[k]
    logdet = _lu_solve(s_mat, sol, 3, lu, piv)
    maha = 0.0
    for k in range(3):
        maha += y[k] * sol[k, 0]
    for k in range(_N):
        acc = 0.0
        for i in range(dz):
            acc += kt[i, k] * y[i]
        x[k] = x[k] + acc
    x[2] = _wrap(x[2])
    for k in range(_N):  # K S
        for j in range(dz):
            acc = 0.0
            for i in range(dz):
                acc += kt[i, k] * s_mat[i, j]
            ks[k, j] = acc
    for i in range(_N):
        for j in range(i, _N):
            acc = 0.0
            for k in range(dz):
                acc += ks[i, k] * kt[k, j]
            p[i, j] = p[i, j] - acc
            if j > i:
                acc2 = 0.0
                for k in range(dz):
                    acc2 += ks[j, k] * kt[k, i]
                p[j, i] = p[j, i] - acc2
    for i in range(_N):
        for j in range(i + 1, _N):
            c = 0.5 * (p[i, j] + p[j, i])
            p[i, j] = c
            p[j, i] = c
    for k in range(_N):
        if not np.isfinite(x[k]):
            return _POST_NOT_FINITE, 0.0
    return _OK, -0.5 * (maha + logdet)


@njit
def _reweight(mu: FloatArray, loglik: FloatArray) -> None:
    """Multiply the mode probabilities ``mu: (M,)`` by the likelihoods, normalise, floor."""
    m = mu.shape[0]
    if m == 1:
        return
    top = np.max(loglik)
    total = 0.0
    for j in range(m):
        mu[j] = mu[j] * np.exp(loglik[j] - top)
        total += mu[j]
    total2 = 0.0
    for j in range(m):
        mu[j] = max(mu[j] / total, 1e-12)
        total2 += mu[j]
    for j in range(m):
        mu[j] /= total2


@njit
def _check_slots(
    x: FloatArray, p: FloatArray, mu: FloatArray, slots: NDArray[np.intp], lat: FloatArray,
    seen: BoolArray, time: float, lat_bias: FloatArray, off_lane: BoolArray,
    map_hold: FloatArray, cfg: FloatArray, info: NDArray[np.int64],
) -> None:  # fmt: skip
    """The guards of the map aid: fall back to the plain filter where needed.

    For each slot of ``slots``, the map-aided bank 0 is replaced by the plain bank 1 (and
    the map aid rests for ``lane_hold`` s) where its position or heading has left the
    plain filter's confidence region (``lane_consistency``), or while the smoothed
    lateral offset from the chosen lane (``lat``, m, taken in where ``seen``) says the
    car drives beside its lane (``lane_bias_limit``).
    """
    m = x.shape[2]
    xm = np.empty(_N)
    pm = np.empty((_N, _N))
    xp = np.empty(_N)
    pp = np.empty((_N, _N))
    d = np.empty((m, _N))
    limit = cfg[_CONSISTENCY]
    for a in range(slots.shape[0]):
        s = slots[a]
        _combine(x[0, s], p[0, s], mu[0, s], xm, pm, d)
        _combine(x[1, s], p[1, s], mu[1, s], xp, pp, d)
        d0 = xm[0] - xp[0]
        d1 = xm[1] - xp[1]
        det = pp[0, 0] * pp[1, 1] - pp[0, 1] * pp[1, 0]
        d2 = (d0 * (pp[1, 1] * d0 - pp[0, 1] * d1) + d1 * (pp[0, 0] * d1 - pp[1, 0] * d0)) / det
        dh = _wrap(xm[2] - xp[2])
        if seen[a]:
            lat_bias[s] = 0.8 * lat_bias[s] + 0.2 * lat[a]
        if abs(lat_bias[s]) > cfg[_BIAS_LIMIT]:
            off_lane[s] = True
        if abs(lat_bias[s]) < 0.5 * cfg[_BIAS_LIMIT]:
            off_lane[s] = False
        if d2 > limit or dh**2 > limit * pp[2, 2] or off_lane[s]:
            x[0, s] = x[1, s]
            p[0, s] = p[1, s]
            mu[0, s] = mu[1, s]
            map_hold[s] = time + cfg[_HOLD]
            info[_RESETS] += 1


@njit
def _frame(
    x: FloatArray, p: FloatArray, mu: FloatArray, pred: NDArray[np.intp],
    meas: NDArray[np.intp], z: FloatArray, allow: BoolArray, time: float, check: bool,
    est: NDArray[np.intp], out_x: FloatArray, out_p: FloatArray, out_mu: FloatArray,
    out_measured: BoolArray, lat: FloatArray, seen: BoolArray, lat_bias: FloatArray,
    off_lane: BoolArray, map_hold: FloatArray, cfg: FloatArray, wm: FloatArray,
    wc: FloatArray, pi: FloatArray, modes: FloatArray, r3: FloatArray, seg: FloatArray,
    owner: NDArray[np.int64], related: BoolArray, info: NDArray[np.int64],
) -> int:  # fmt: skip
    """One tracker step of the given slots, in place on the filter banks.

    The banks are ``x: (B, C, M, 5)``, ``p: (B, C, M, 5, 5)``, ``mu: (B, C, M)``. Returns
    ``_OK`` or the code of what diverged (its bank, slot position and mode in ``info``).
    Steps:

    1. predict the slots ``pred`` of every bank (IMM mixing with the Markov matrix
       ``pi: (M, M)``, UKF predict with the process noise of ``modes: (M, 2)``);
    2. update the slots ``meas`` with ``z: (len(meas), 3)``: bank 0 with the lane
       pseudo-measurements where ``allow`` and there is a map (B = 2), bank 1 plainly;
       reweight the modes; ``lat`` and ``seen`` get the measured lateral offset (m) from
       the chosen lane and whether every mode found one;
    3. with ``check``, the guards against the plain filter (:func:`_check_slots`);
    4. the combined estimates of the slots ``est`` into ``out_x: (E, 5)``,
       ``out_p: (E, 5, 5)``, ``out_mu: (E, M)``, and whether each was in ``meas``.
    """
    banks, _, m, _ = x.shape
    dt = cfg[_DT]
    work = np.empty((11, 11, _N))
    piv = np.empty(_N, dtype=np.int64)
    xm = np.empty((m, _N))
    pm = np.empty((m, _N, _N))
    w = np.empty(m)
    c = np.empty(m)
    d = np.empty((m, _N))
    q = np.empty((_N, _N))
    g = np.empty((_N, 2))
    loglik = np.empty(m)
    lane = np.empty(_N)
    lane_d2 = np.empty(related.shape[0])
    z5 = np.zeros(_N)
    r5 = np.zeros((_N, _N))
    r5[:3, :3] = r3
    sig = work[2, :11, :_N]
    a_mat = work[0, :_N, :_N]
    lower = work[1, :_N, :_N]
    dev = work[4, :11, :_N]
    # 1. predict
    for b in range(banks):
        for ai in range(pred.shape[0]):
            s = pred[ai]
            if m > 1:
                for j in range(m):
                    acc = 0.0
                    for i in range(m):
                        acc += mu[b, s, i] * pi[i, j]
                    c[j] = acc
                for j in range(m):
                    for i in range(m):
                        w[i] = mu[b, s, i] * pi[i, j] / max(c[j], 1e-300)
                    _mixture(x[b, s], p[b, s], w, xm[j], pm[j], d)
                mu[b, s] = c
            else:
                xm[0] = x[b, s, 0]
                pm[0] = p[b, s, 0]
            for j in range(m):
                _process_covariance(xm[j, 2], dt, modes[j, 0], modes[j, 1], q, g)
                code = _sigma_points(xm[j], pm[j], cfg, a_mat, lower, sig, info)
                if code == _OK:
                    _ctrv(sig, dt)
                    _unscented(sig, wm, wc, q, -1, x[b, s, j], p[b, s, j], dev)
                    for k in range(_N):
                        if not np.isfinite(x[b, s, j, k]):
                            code = _PRIOR_NOT_FINITE
                if code != _OK:
                    info[_ERR_PHASE], info[_ERR_BANK], info[_ERR_POS], info[_ERR_MODE] = 0, b, ai, j
                    return code
    # 2. update
    for b in range(banks):
        for ai in range(meas.shape[0]):
            s = meas[ai]
            lat_sum = 0.0
            all_found = True
            for j in range(m):
                xj = x[b, s, j]
                pj = p[b, s, j]
                if b == 0 and banks == 2:
                    found = _lookup(xj[0], xj[1], xj[2], cfg, seg, owner, related, lane_d2, lane)
                    n0 = -lane[3]
                    n1 = lane[2]
                    lat_sum += (z[ai, 0] - lane[0]) * n0 + (z[ai, 1] - lane[1]) * n1
                    all_found = all_found and found
                    found = found and allow[ai]
                    quad = n0 * pj[0, 0] * n0 + n0 * pj[0, 1] * n1
                    quad += n1 * pj[1, 0] * n0
                    quad += n1 * pj[1, 1] * n1
                    var_lat = quad + cfg[_LANE_VAR]
                    off = (xj[0] - lane[0]) * n0 + (xj[1] - lane[1]) * n1
                    dh = _wrap(xj[2] - lane[4])
                    var_h = pj[2, 2] + cfg[_LANE_H_VAR]
                    use = (found and off**2 <= cfg[_GATE2] * var_lat
                           and dh**2 <= cfg[_GATE2] * var_h)  # fmt: skip
                    r5[3, 3] = cfg[_LANE_VAR] if use else 1e12
                    r5[4, 4] = cfg[_LANE_H_VAR] if use else 1e12
                    z5[:3] = z[ai]
                    code, loglik[j] = _ukf_update(xj, pj, z5, r5, lane, 5, cfg, wm, wc, work,
                                                  piv, info)  # fmt: skip
                else:
                    code, loglik[j] = _ukf_update(xj, pj, z[ai], r3, lane, 3, cfg, wm, wc, work,
                                                  piv, info)  # fmt: skip
                if code != _OK:
                    info[_ERR_PHASE], info[_ERR_BANK], info[_ERR_POS], info[_ERR_MODE] = 1, b, ai, j
                    return code
            _reweight(mu[b, s], loglik)
            if b == 0:
                lat[ai] = lat_sum / m
                seen[ai] = all_found
    # 3. the guards against the plain filter
    if check and banks == 2:
        _check_slots(x, p, mu, meas, lat, seen, time, lat_bias, off_lane, map_hold, cfg, info)
    # 4. the estimates
    flag = np.zeros(x.shape[1], dtype=np.bool_)
    for ai in range(meas.shape[0]):
        flag[meas[ai]] = True
    for ai in range(est.shape[0]):
        s = est[ai]
        _combine(x[0, s], p[0, s], mu[0, s], out_x[ai], out_p[ai], d)
        out_mu[ai] = mu[0, s]
        out_measured[ai] = flag[s]
    return _OK
