"""Trajectory forecasts: UKF state + policy prediction -> route hypotheses (paper section 4).

For each tracked car, :class:`Forecaster` lists the routes it may take from where it is
(on an approach: enter and leave at exit k, for every other arm; on the ring: leave at
the next exit, or stay on the ring; on an exit: keep the lane), gives each a probability
(summing to one), and forward-simulates each from the UKF estimate: the CTRV model at the
estimated speed, steered by pure pursuit along the route's centreline (the policies of
:mod:`predictor.policies`), for every sigma point of the state's covariance. The sigma
points' spread, plus the future accelerations the car may make (``accel_std``, an along
-track variance growing as ``(accel_std t^2 / 2)^2``, and ``lateral_std`` across it), give
each hypothesis a position mean and covariance at every future step.

Probabilities. On an approach the exits are equally likely (no U-turns). On the ring, the
next exit is taken with the geometric probability of :func:`predictor.exit_intent.geometric_prior`
(entry arm and exits passed), combined with CHAMP's merge posterior when it is given
(:meth:`~predictor.exit_intent.ExitIntentModel.combine`).

Everything is batched: all cars, hypotheses and sigma points are simulated together in
one array program (no Python loop over cars in the simulation), on route centrelines
resampled every ``ds`` metres so that a lookahead point is one index away.

Baselines in the same API (``model=``): ``"cv"`` (constant velocity along the estimated
heading) and ``"ctrv"`` (the UKF state rolled forward with constant yaw rate, no map),
each one hypothesis with probability 1.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from predictor.exit_intent import ExitIntentModel, exits_passed, geometric_prior
from predictor.roadmap import RoadMap
from predictor.tracks import Tracks
from predictor.ukf import MerweSigmaPoints
from predictor.validation import require_positive

FloatArray = NDArray[np.float64]
Model = Literal["policy", "ctrv", "cv"]


@dataclass(frozen=True)
class ForecastParams:
    """Settings of the forecaster.

    Attributes:
        horizon: How far ahead, s (up to 5 s).
        dt: Step of the forecast, s.
        accel_std: Std of the car's future acceleration, m/s^2 (along-track spread).
        lateral_std: Std of the lateral deviation from the route, m (added at every step).
        lookahead_time: Pure-pursuit lookahead, s of travel.
        lookahead_min: Shortest lookahead, m.
        ds: Spacing of the resampled route centrelines, m.
        max_angle: Largest heading difference to a lane that can be matched, rad.
        merge_evidence_reach: CHAMP's merge posterior counts as evidence about the next
            exit only this close to it (m along the ring; CHAMP starts a merge at most
            2 m before a connection, see ``PolicyParams.merge_reach``).
        comfort_decel: Deceleration with which drivers slow for a lower limit ahead (the
            route's allowed speed profile), m/s^2.
        speed_tau: Time constant of a driver's speed toward the allowed speed times the
            driver's own factor (its speed over the allowed speed at t0), s.
        max_accel: Largest acceleration in the forecast, m/s^2.
        max_decel: Largest deceleration in the forecast, m/s^2.
    """

    horizon: float = 3.0
    dt: float = 0.1
    accel_std: float = 1.0
    lateral_std: float = 0.3
    lookahead_time: float = 0.6
    lookahead_min: float = 4.0
    ds: float = 0.5
    max_angle: float = 1.0
    merge_evidence_reach: float = 3.0
    comfort_decel: float = 2.0
    speed_tau: float = 1.5
    max_accel: float = 2.0
    max_decel: float = 3.5

    def __post_init__(self) -> None:
        require_positive(self, "horizon", "dt", "accel_std", "lateral_std", "lookahead_time",
                         "lookahead_min", "ds", "max_angle", "comfort_decel",
                         "merge_evidence_reach",
                         "speed_tau", "max_accel", "max_decel")  # fmt: skip
        if self.horizon > 5.0 + 1e-9:
            raise ValueError(f"ForecastParams.horizon must be at most 5 s, got {self.horizon!r}")

    @property
    def steps(self) -> int:
        """Number of forecast steps."""
        return round(self.horizon / self.dt)


@dataclass(frozen=True)
class Hypothesis:
    """One route a car may take, with its forecast.

    Attributes:
        name: ``exit <arm>``, ``stay``, ``lane_keep`` or the baseline's name.
        exit_arm: Arm of the exit the route leaves by, if any.
        probability: Probability of the route.
        mean: (H, 2) forecast positions at ``t0 + dt, ..., t0 + horizon``, m.
        cov: (H, 2, 2) their covariances, m^2.
    """

    name: str
    exit_arm: int | None
    probability: float
    mean: FloatArray
    cov: FloatArray


@dataclass(frozen=True)
class CarContext:
    """What the forecaster knows about a car beyond its state.

    Attributes:
        entry_arm: Arm it came from (None if unknown).
        exits_passed: Exits it has passed on the ring.
        merge_probability: CHAMP's current merge posterior, if known.
    """

    entry_arm: int | None = None
    exits_passed: int = 0
    merge_probability: float | None = None


class Forecaster:
    """Forecast every car's route hypotheses in one batched simulation.

    Args:
        road: The roundabout.
        params: Settings.
        model: ``"policy"`` (route hypotheses on the map), ``"ctrv"`` or ``"cv"``.
    """

    def __init__(
        self, road: RoadMap, params: ForecastParams | None = None, model: Model = "policy"
    ) -> None:
        if model not in ("policy", "ctrv", "cv"):
            raise ValueError(f"unknown forecast model {model!r}; use policy, ctrv or cv")
        self.road = road
        self.params = params or ForecastParams()
        self.model = model
        # symmetric points with equal positive weights (alpha 1, beta 0, kappa 0): the
        # routes are strongly nonlinear, and a negative central weight (the filter's
        # alpha 0.5, kappa -2) turned small divergences of the outer points into a mean
        # far off the road
        # Policy routes steer by pure pursuit, so the yaw rate does not enter: their sigma
        # points span x, y, heading and speed only (9 points, not 11).
        self._dims = 4 if model == "policy" else 5
        self._points = MerweSigmaPoints(self._dims, 1.0, 0.0, 0.0)
        self._wm, self._wc = self._points.weights()
        self._next: dict[str, list[tuple[str, str, tuple[str, ...]]]] = {}
        for c in road.connections:
            self._next.setdefault(c.from_lane, []).append((c.kind, c.to_lane, c.via))
        self._routes: dict[tuple[str, int | None], FloatArray] = {}
        self._continue: dict[str, str] = {}
        for c in road.connections:
            chain = [*c.via, c.to_lane]
            for a, b in itertools.pairwise(chain):
                self._continue[a] = b

    # ------------------------------------------------------------------ routes
    def routes(
        self,
        xy: FloatArray,
        heading: float,
        context: CarContext,
        match: tuple[str, float] | None = None,
    ) -> list[tuple[str, int | None, float, FloatArray]]:
        """Route hypotheses of one car: (name, exit arm, probability, route).

        A route is (M, 3): the centreline every ``ds`` m from the car on, and the speed the
        car may drive at each point (m/s, NaN without speed limits in the map).

        ``match`` is the car's lane and arc position on it, if already known.
        """
        if match is None:
            ids, _, along = self.road.nearest_lane(
                np.asarray(xy, dtype=np.float64)[None], np.array([heading]), self.params.max_angle
            )
            match = (ids[0], float(along[0]))
        lane = self.road.lane(match[0])
        s = match[1]
        n_arms = len(self.road.arms)
        out: list[tuple[str, int | None, float]] = []
        if lane.kind in ("approach", "entry_connection"):
            entry = lane.arm if context.entry_arm is None else context.entry_arm
            dests = [a.index for a in self.road.arms if a.index != entry and a.exit_edges]
            out = [(f"exit {d}", d, 1.0 / len(dests)) for d in dests]
        elif lane.kind in ("ring", "ring_connection"):
            nxt_exit = self._next_exit_arm(lane.id)
            p = 0.0
            if nxt_exit is not None:
                p = geometric_prior(n_arms, context.entry_arm, nxt_exit, context.exits_passed)
                near = self._distance_to_exit(lane.id, s) <= self.params.merge_evidence_reach
                if context.merge_probability is not None and near and 0.0 < p < 1.0:
                    # CHAMP's merge posterior says whether the car is merging now: evidence
                    # about this exit only where a merge into it can have begun
                    p = ExitIntentModel.combine(p, context.merge_probability)
                if p > 0:
                    out.append((f"exit {nxt_exit}", nxt_exit, p))
            if p < 1:
                out.append(("stay", None, 1.0 - p))
        else:
            out.append(("lane_keep", lane.arm, 1.0))
        result = []
        for name, arm, prob in out:
            route = self._cached_route(lane.id, arm if name != "stay" else None)
            first = min(int(s / self.params.ds) + 1, len(route) - 1)
            head = np.array([[xy[0], xy[1], route[first, 2]]])
            result.append((name, arm, prob, np.concatenate([head, route[first:]])))
        return result

    def _cached_route(self, lane_id: str, exit_arm: int | None) -> FloatArray:
        """The route from the start of ``lane_id`` leaving by ``exit_arm``, every ``ds`` m.

        Returns (M, 3): the points and the speed a car may have at each, m/s: the lowest
        of the limits ahead, each reachable with ``comfort_decel`` (NaN where the map has
        no speed limits).
        """
        key = (lane_id, exit_arm)
        route = self._routes.get(key)
        if route is None:
            length = 60.0 + 25.0 * self.params.horizon + self.road.lane(lane_id).length
            pts, limits = self._follow(lane_id, -1.0, exit_arm, length)
            xy, vmax = self._resample(pts, limits)
            allow = vmax.copy()
            two_b_ds = 2.0 * self.params.comfort_decel * self.params.ds
            for i in range(len(allow) - 2, -1, -1):
                allow[i] = min(allow[i], math.sqrt(allow[i + 1] ** 2 + two_b_ds))
            route = np.column_stack([xy, allow])
            self._routes[key] = route
        return route

    def _distance_to_exit(self, lane_id: str, s: float) -> float:
        """Distance (m, along the ring) from arc position ``s`` on a ring lane to the next exit."""
        dist = self.road.lane(lane_id).length - s
        cur, guard = lane_id, 0
        while guard < 64:
            guard += 1
            if any(kind == "exit_connection" for kind, _, _ in self._next.get(cur, [])):
                return max(dist, 0.0)
            nxt = self._continue.get(cur)
            if nxt is None:
                ring = [(t, v) for k, t, v in self._next.get(cur, []) if k == "ring_connection"]
                if not ring:
                    return math.inf
                to_lane, via = ring[0]
                nxt = via[0] if via else to_lane
            cur = nxt
            dist += self.road.lane(cur).length
        return math.inf

    def _next_exit_arm(self, lane_id: str) -> int | None:
        cur, guard = lane_id, 0
        while guard < 64:
            guard += 1
            for kind, to_lane, _ in self._next.get(cur, []):
                if kind == "exit_connection":
                    return self.road.lane(to_lane).arm
            nxt = self._continue.get(cur)
            if nxt is None:
                ring = [(t, v) for k, t, v in self._next.get(cur, []) if k == "ring_connection"]
                if not ring:
                    return None
                to_lane, via = ring[0]
                nxt = via[0] if via else to_lane
            cur = nxt
        return None

    def _follow(
        self, lane_id: str, s: float, exit_arm: int | None, length: float
    ) -> tuple[FloatArray, FloatArray]:
        """Centreline from arc position ``s`` on ``lane_id`` along a route, ``length`` m long.

        At the ring the route leaves by ``exit_arm`` (or stays on the ring when None); after
        the last lane it goes straight on. Also returns the speed limit of the segment that
        ends at each point (NaN where unknown).
        """
        lane = self.road.lane(lane_id)
        shape = lane.shape
        seg = np.hypot(*np.diff(shape, axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        keep = cum > s
        pts = [shape[keep]]
        limit = lane.speed if lane.speed is not None else math.nan
        speeds = [np.full(int(np.sum(keep)), limit)]
        total = float(cum[-1] - s)
        cur = lane_id
        guard = 0
        while total < length and guard < 64:
            guard += 1
            nxt = self._continue.get(cur)
            if nxt is None:
                options = self._next.get(cur, [])
                chosen = None
                if self.road.lane(cur).kind == "ring":
                    for kind, to_lane, via in options:
                        if kind == "exit_connection" and self.road.lane(to_lane).arm == exit_arm:
                            chosen = (*via, to_lane)
                    if chosen is None:
                        for kind, to_lane, via in options:
                            if kind == "ring_connection":
                                chosen = (*via, to_lane)
                elif options:
                    kind, to_lane, via = options[0]
                    chosen = (*via, to_lane)
                if chosen is None:
                    break
                nxt = chosen[0]
            nxt_lane = self.road.lane(nxt)
            shape = nxt_lane.shape
            pts.append(shape[1:])
            limit = nxt_lane.speed if nxt_lane.speed is not None else math.nan
            speeds.append(np.full(len(shape) - 1, limit))
            total += float(np.sum(np.hypot(*np.diff(shape, axis=0).T)))
            cur = nxt
        ahead = [p for p in pts if len(p)]
        last = self.road.lane(cur).shape
        d = last[-1] - last[-2]  # straight on along the last lane's last segment
        d = d / max(float(np.hypot(*d)), 1e-9)
        end = ahead[-1][-1] if ahead else last[-1]
        tail = end + max(length - total, 5.0) * d
        spd = [v for v in speeds if len(v)]
        tail_speed = spd[-1][-1:] if spd else np.array([limit])
        return np.vstack([*ahead, tail[None]]), np.concatenate([*spd, tail_speed])

    def _resample(self, pts: FloatArray, limits: FloatArray) -> tuple[FloatArray, FloatArray]:
        seg = np.hypot(*np.diff(pts, axis=0).T)
        keep = np.concatenate([[True], seg > 1e-6])
        pts, limits = pts[keep], limits[keep]
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        s = np.arange(0.0, cum[-1], self.params.ds)
        xy = np.column_stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])])
        seg_of = np.clip(np.searchsorted(cum, s, side="right"), 1, len(limits) - 1)
        return xy, limits[seg_of]

    # ------------------------------------------------------------------ forecasting
    def forecast(
        self,
        states: FloatArray,
        covs: FloatArray,
        contexts: Sequence[CarContext] | None = None,
    ) -> list[list[Hypothesis]]:
        """Hypotheses of every car.

        Args:
            states: (N, 5) UKF states ``[x m, y m, theta rad, v m/s, omega rad/s]``.
            covs: (N, 5, 5) their covariances.
            contexts: Per car, what is known beyond the state (default: nothing).

        Returns:
            Per car, its hypotheses (probabilities summing to 1), most likely first.
        """
        states = np.asarray(states, dtype=np.float64).reshape(-1, 5)
        covs = np.asarray(covs, dtype=np.float64).reshape(-1, 5, 5)
        n = len(states)
        if n == 0:
            return []
        if not np.all(np.isfinite(states)):
            raise ValueError("forecast: a state is not finite")
        ctx = list(contexts) if contexts is not None else [CarContext()] * n
        if len(ctx) != n:
            raise ValueError(f"{n} states but {len(ctx)} contexts")
        if self.model == "policy":
            ids, _, along = self.road.nearest_lane(
                states[:, :2], states[:, 2], self.params.max_angle
            )
            routes = [
                self.routes(states[i, :2], float(states[i, 2]), ctx[i], (ids[i], float(along[i])))
                for i in range(n)
            ]
        else:
            routes = [[(self.model, None, 1.0, np.zeros((0, 3)))] for _ in range(n)]
        sig = self._sigma_points(states, covs)  # (N, S, 5)
        owner = np.array([i for i in range(n) for _ in routes[i]])
        paths = [r[3] for i in range(n) for r in routes[i]]
        traj = self._simulate(sig[owner], paths)  # (R, S, H, 3): x, y, theta
        px, py = traj[..., 0], traj[..., 1]  # (R, S, H)
        mx = np.tensordot(self._wm, px, axes=(0, 1))  # (R, H)
        my = np.tensordot(self._wm, py, axes=(0, 1))
        dx, dy = px - mx[:, None], py - my[:, None]
        cov = self._growth(traj)
        cov[..., 0, 0] += np.tensordot(self._wc, dx * dx, axes=(0, 1))
        cov[..., 1, 1] += np.tensordot(self._wc, dy * dy, axes=(0, 1))
        cxy = np.tensordot(self._wc, dx * dy, axes=(0, 1))
        cov[..., 0, 1] += cxy
        cov[..., 1, 0] += cxy
        mean = np.stack([mx, my], axis=-1)
        out: list[list[Hypothesis]] = []
        k = 0
        for i in range(n):
            total = sum(r[2] for r in routes[i])
            hyps = []
            for name, arm, p, _ in routes[i]:
                hyps.append(Hypothesis(name, arm, p / total, mean[k], cov[k]))
                k += 1
            hyps.sort(key=lambda h: -h.probability)
            out.append(hyps)
        return out

    def _sigma_points(self, x: FloatArray, p: FloatArray) -> FloatArray:
        """Symmetric sigma points (N, 2d+1, 5) over the first ``d`` state components."""
        pts, d = self._points, self._dims
        sub = p[:, :d, :d]
        a = 0.5 * (sub + np.swapaxes(sub, 1, 2)) * (pts.n + pts.lambda_)
        w, v = np.linalg.eigh(a)
        root = v * np.sqrt(np.maximum(w, 0.0))[:, None, :]  # columns: scaled eigenvectors
        rows = np.swapaxes(root, 1, 2)  # (N, d, d)
        sig = np.repeat(x[:, None, :], pts.num_points, axis=1)
        sig[:, 1 : d + 1, :d] += rows
        sig[:, d + 1 :, :d] -= rows
        sig[..., 3] = np.maximum(sig[..., 3], 0.0)
        return sig

    def _simulate(self, sig: FloatArray, paths: list[FloatArray]) -> FloatArray:
        """Roll every (route, sigma point) forward: (R, S, H, 3)."""
        prm = self.params
        r, s = sig.shape[:2]
        h = prm.steps
        x, y, th, v0, om = (sig[..., i].copy() for i in range(5))
        v = v0
        out = np.empty((r, s, h, 3))
        if self.model in ("cv", "ctrv"):
            if self.model == "cv":
                om = np.zeros_like(om)
            for k in range(h):
                x, y, th = _ctrv_step(x, y, th, v, om, prm.dt)
                out[:, :, k, 0], out[:, :, k, 1], out[:, :, k, 2] = x, y, th
            return out
        # all routes end to end in flat arrays: a lookup is one np.take with an offset
        lengths = np.array([len(p) for p in paths], dtype=np.intp)
        start = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        flat = np.concatenate(paths)  # (sum M, 3)
        px, py, allow = flat[:, 0].copy(), flat[:, 1].copy(), flat[:, 2].copy()
        base = np.repeat(start, s).reshape(r, s)
        last = np.repeat(lengths - 1, s).reshape(r, s)
        inv_ds = 1.0 / prm.ds
        prog = np.zeros((r, s))  # arc length travelled along the route, m
        # each driver's own speed relative to what the road allows (SUMO's speedFactor);
        # a car slower than 2 m/s (queued, yielding) is assumed to keep its speed
        allow0 = allow[start][:, None]
        known = np.isfinite(allow0) & (v0 > 2.0)
        factor = np.clip(v0 / np.where(np.isfinite(allow0), allow0, 1.0), 0.6, 1.4)
        use_speed = bool(np.any(known))
        for k in range(h):
            if use_speed:
                here = np.take(allow, base + np.minimum((prog * inv_ds).astype(np.intp), last))
                acc = np.clip((factor * here - v) / prm.speed_tau, -prm.max_decel, prm.max_accel)
                v = np.where(known, np.maximum(v + acc * prm.dt, 0.0), v)
            look = np.maximum(v * prm.lookahead_time, prm.lookahead_min)
            idx = base + np.minimum(((prog + look) * inv_ds).astype(np.intp), last)
            alpha = np.arctan2(np.take(py, idx) - y, np.take(px, idx) - x) - th
            omega = 2.0 * v * np.sin(alpha) / look
            x, y, th = _ctrv_step(x, y, th, v, omega, prm.dt)
            prog += v * prm.dt
            out[:, :, k, 0], out[:, :, k, 1], out[:, :, k, 2] = x, y, th
        return out

    def _growth(self, traj: FloatArray) -> FloatArray:
        """Covariance of future accelerations and lateral wandering, (R, H, 2, 2)."""
        prm = self.params
        t = prm.dt * np.arange(1, prm.steps + 1)
        along = (0.5 * prm.accel_std * t**2) ** 2  # (H,)
        across = prm.lateral_std**2 * np.minimum(t, 1.0)
        th = traj[:, 0, :, 2]  # the central sigma point's heading, (R, H)
        c, s = np.cos(th), np.sin(th)
        a, b = along[None, :], across[None, :]
        out: FloatArray = np.empty((*th.shape, 2, 2))
        out[..., 0, 0] = a * c * c + b * s * s
        out[..., 1, 1] = a * s * s + b * c * c
        out[..., 0, 1] = out[..., 1, 0] = (a - b) * c * s
        return out


def _ctrv_step(
    x: FloatArray, y: FloatArray, th: FloatArray, v: FloatArray, omega: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One CTRV step (eqs. 7-8), sinc by its series (relative error < 2e-8 for |omega dt| < 0.4)."""
    half = 0.5 * omega * dt
    h2 = half * half
    dist = v * dt * (1.0 - h2 / 6.0 + h2 * h2 / 120.0)
    mid = th + half
    return x + dist * np.cos(mid), y + dist * np.sin(mid), th + omega * dt


@dataclass(frozen=True)
class ForecastRow:
    """One row of the ``forecast`` CSV (positions in m, times in s)."""

    track_id: str
    t0: float
    hypothesis: str
    probability: float
    time: float
    x: float
    y: float
    std_x: float
    std_y: float
    cov_xy: float


def forecast_table(
    tracks: Tracks,
    road: RoadMap,
    *,
    params: ForecastParams | None = None,
    every: float = 1.0,
    model: Model = "policy",
    filtered: bool = True,
) -> list[ForecastRow]:
    """Forecasts of every track every ``every`` seconds, from data up to each t0 (causal).

    The measurements go through the causal map-aided tracker (unless ``filtered`` is
    False: the input already holds estimates, with ``speed`` and ``yaw_rate`` columns),
    and online CHAMP gives each car's merge posterior; the entry arm and the exits passed
    come from the lanes the estimates matched so far.
    """
    from predictor.champ import merge_probability, segment_track
    from predictor.estimation import run_filter
    from predictor.policies import ESTIMATE_RESIDUALS
    from predictor.tracker import FilterParams

    params = params or ForecastParams()
    if not (math.isfinite(every) and every > 0):
        raise ValueError(f"every must be a positive number of seconds, got {every!r}")
    dt = tracks.time_step()
    if filtered:
        est = run_filter(tracks, road=road)
        states, covs = est.x, est.P
    else:
        if tracks.speed is None or tracks.yaw_rate is None:
            raise ValueError("unfiltered forecasts need speed and yaw_rate columns")
        states = np.column_stack(
            [tracks.x, tracks.y, tracks.heading, tracks.speed, tracks.yaw_rate]
        )
        small = np.diag([0.01, 0.01, 1e-4, 0.01, 1e-4])
        covs = np.repeat(small[None], len(tracks), axis=0)
    step = max(1, round(every / dt))
    fc = Forecaster(road, params, model)
    residuals = ESTIMATE_RESIDUALS
    rows: list[ForecastRow] = []
    for tid, idx in tracks.groups():
        ids, _, _ = road.nearest_lane(states[idx, :2], states[idx, 2], params.max_angle)
        kinds = [road.lane(i).kind for i in ids]
        _, online, prob = segment_track(
            states[idx, :2], states[idx, 2], states[idx, 3], dt, road, None, residuals
        )
        entry = next((road.lane(i).arm for i in ids if road.lane(i).kind == "approach"), None)
        # the tracker's first init_samples - 1 estimates are fitted after the fact: skip them
        first = FilterParams().init_samples - 1 if filtered else 0
        origins = list(range(first, len(idx), step))
        ctx = []
        for k in origins:
            passed = exits_passed(kinds[: k + 1])
            merge = merge_probability(online[k], float(prob[k]))
            ctx.append(CarContext(entry_arm=entry, exits_passed=passed, merge_probability=merge))
        sel = idx[origins]
        hyps = fc.forecast(states[sel], covs[sel], ctx)
        for row, hy in zip(sel, hyps, strict=True):
            t0 = float(tracks.time[row])
            for h in hy:
                for j in range(params.steps):
                    c = h.cov[j]
                    rows.append(ForecastRow(
                        str(tid), t0, h.name, h.probability, t0 + (j + 1) * params.dt,
                        float(h.mean[j, 0]), float(h.mean[j, 1]), math.sqrt(c[0, 0]),
                        math.sqrt(c[1, 1]), float(c[0, 1]),
                    ))  # fmt: skip
    return rows
