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

Everything is batched, in compiled kernels (numba, :func:`predictor._jit.njit`): one lane
match for all cars (:class:`~predictor.lanematch.LaneMatcher`, or the caller's), the
hypotheses from per-lane tables (lane kind, next exit arm, the lanes up to it; routes
from each lane's start, resampled every ``ds`` metres so that a lookahead point is one
index away, built the first time a car is on the lane), then the sigma points, the
simulation of every car x hypothesis x sigma point and the moments in one kernel call;
only the :class:`Hypothesis` objects are built in Python. A hypothesis whose route equals
an earlier one of the same car as far as that run looked ahead reuses its forecast (the
same arithmetic; about half the hypotheses of cars away from a junction).

Why numba: the work is a short serial loop per sigma point (30 steps of pure pursuit,
each needing the previous step's position) over a few dozen hypotheses. numpy can batch
it only across the points, paying ~10 array operations of a few microseconds per step
whatever the batch size, plus per-car Python to set up the routes; compiled, one step of
one sigma point costs ~30 ns. Headings are carried as (cos, sin) and turned by rotations,
and pure pursuit's sin(alpha) comes from a cross product instead of an angle difference:
the same model as the angle form, equal to it to ~1e-12 m over a 3 s forecast
(``tests/test_forecast.py`` checks the per-car code's stored forecasts to 1e-9).
Cost per call (``scripts/bench_forecast.py``, policy model each car alone, 3 s at 0.1 s,
2-core VM): 0.16 ms for 10 cars, 0.72 ms for 50, 2.8 ms for 200 (before: 1.8, 4.9 and
21 ms); the baselines ~4-5 us per car. The interaction-aware scene of 50 cars of a dense
recording takes 3.8 ms (each car alone 1.2 ms, on the same day). The kernels compile once
per machine in ~30 s (numba's on-disk cache) and load in ~0.5 s.

Baselines in the same API (``model=``): ``"cv"`` (constant velocity along the estimated
heading) and ``"ctrv"`` (the UKF state rolled forward with constant yaw rate, no map),
each one hypothesis with probability 1.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from predictor._jit import njit
from predictor.lanematch import LaneMatcher
from predictor.roadmap import RoadMap
from predictor.tracks import Tracks
from predictor.ukf import MerweSigmaPoints
from predictor.validation import require_positive

if TYPE_CHECKING:
    from predictor.tracker import FilterParams

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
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
        interaction: Forecast the cars as one scene (below); False: each car alone, at
            its own speed profile (the model before, kept for comparison).
        vehicle_length: Length of a car whose ``CarContext.length`` is not given, m
            (gaps are between bumpers: centre to centre less half of each car's length);
            SUMO's default passenger car is 5 m. The speed limits' front-bumper shift
            uses it for every car (the routes are shared).
        min_gap: IDM's standstill gap, m (SUMO's ``minGap`` default 2.5 m).
        time_headway: IDM's time headway, s (SUMO's ``tau`` default 1 s).
        critical_gap: A car at its yield line enters when the first ring car that will
            pass its merge arrives there at least this long after it has cleared it, s.
        conflict_probability: A ring car counts as a conflict at a merge when its
            hypotheses through the merge add up to at least this.
        speed_factor: With ``interaction``, the speed over the allowed speed of a driver
            whose ``CarContext.speed_factor`` is not given (SUMO's ``speedFactor`` mean
            1). The car's own speed at t0 is often a queue's or a curve's: taking the
            factor from it left accelerating cars behind; :class:`~predictor.stack.PredictionStack`
            estimates each driver's from its history (:mod:`predictor.speed_factor`).
        diverge_gap: Where a ring lane splits (into its exit and the ring on, or several
            lanes), a car matched to one branch while that branch is within this many
            metres of another is forecast from the lane before the split, with the
            hypotheses of every branch (see below), m; 0: never (the model before).
        merge_evidence_clip: CHAMP's merge posterior counts as evidence clipped to
            ``[clip, 1 - clip]`` (a likelihood ratio of at most 9 at 0.1): near an exit it
            is often near 0 or 1 and wrong, which overruled a lit indicator (paper
            scenario, 200 s, compliance 1: exit choice 0.89 with 1e-9, 0.99 with 0.1;
            without indicators 0.567 either way).

    The interaction-aware model (``interaction``, the default): every car's most likely
    route is simulated first, all cars together (arc length and speed, 0.1 s steps);
    then each hypothesis x sigma point drives its route with its acceleration limited by
    IDM's interaction term behind the nearest car ahead on its lanes (at that car's
    scene position and speed), and, before its yield line (the start of its entry
    connection), by stopping there unless the gap is accepted (``critical_gap``; a car
    that could not stop with its centre before the line goes on). Speed limits bind
    from where the front bumper reaches a lane, as in SUMO. Measured on the paper
    scenario (200 s, paper noise, ``scripts/evaluate_forecast.py --set ...``): FDE at
    3 s 4.36 m alone -> 3.25 m; critical gap 0.5 / 1 / 1.5 / 2.5 s: 3.25 / 3.25 / 3.27 /
    3.31 m (approach zone 2.93 / 2.93 / 2.98 / 3.08 m); the driver's factor from its own
    speed instead of 1: 4.04 m, 1.05: 3.46 m. ``speed_tau`` and ``max_accel`` (1.5 s and
    2 m/s^2 before) were chosen on all three shipped scenarios (300 s each, FDE at 3 s,
    paper / three-arm / two-lane): 1.5 s, 2.0: 3.28 / 2.99 / 3.46 m; 1.0 s, 2.0: 3.20 /
    2.89 / 3.38 m; 1.0 s, 2.5: 3.18 / 2.86 / 3.35 m; 0.7 s, 2.5: 3.16 / 2.82 / 3.32 m
    (SUMO's cars accelerate at up to 2.6 m/s^2 less their dawdling); a headway of 0.8 s
    instead of 1 s: worse on all three. :data:`PREVIOUS_MODEL` is the model before.

    Without speed limits (lanelet2 maps), a car relaxes to its own speed at t0 and the
    interaction only holds it back: IDM's term alone is up to ``max_accel`` toward a far
    leader, and it took OF's clean forecasts (``scripts/evaluate_real.py``) from 3.59 to
    5.72 m at 3 s; now 3.63 m.

    Three more pieces (300 s, paper noise, no indicators, FDE at 3 s and the 95%
    calibration). Each driver's own speed factor (``CarContext.speed_factor``, estimated
    by the stack): paper 3.04 -> 2.43 m, three-arm 2.71 -> 2.10 m, mini 3.41 -> 3.17 m
    (:mod:`predictor.speed_factor`). The centre of a car of length L on the chord between
    its bumpers (SUMO keeps both on the lane; so do real long vehicles' wheels, off
    -tracking inside a curve): calibration on the mini roundabout 0.881 -> 0.950 (its
    12 m buses 0.760 -> 0.955), at 0.01-0.03 m more FDE on the others (paper 2.43 ->
    2.46 m). And ``diverge_gap``: a car just past the split of an exit from the ring was
    matched to the wrong branch often (cars matched to the ring branch in its first 2 m
    left there half the time), and forecast 30 m off; on paper, cars on an exit
    connection 7.4 -> 5.8 m, all 3.11 -> 3.04 m; 0.5 m: 3.06 m, 1.5 m: as 1 m.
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
    speed_tau: float = 0.7
    max_accel: float = 2.5
    max_decel: float = 3.5
    interaction: bool = True
    vehicle_length: float = 5.0
    min_gap: float = 2.5
    time_headway: float = 1.0
    critical_gap: float = 1.0
    conflict_probability: float = 0.5
    speed_factor: float = 1.0
    merge_evidence_clip: float = 0.1
    diverge_gap: float = 1.0

    def __post_init__(self) -> None:
        require_positive(self, "horizon", "dt", "accel_std", "lateral_std", "lookahead_time",
                         "lookahead_min", "ds", "max_angle", "comfort_decel",
                         "merge_evidence_reach", "speed_tau", "max_accel", "max_decel",
                         "vehicle_length", "min_gap", "time_headway", "critical_gap",
                         "conflict_probability", "speed_factor", "merge_evidence_clip")  # fmt: skip
        gap = self.diverge_gap
        if isinstance(gap, bool) or not isinstance(gap, (int, float)) or not gap >= 0:
            raise ValueError(f"ForecastParams.diverge_gap must be a number >= 0, got {gap!r}")
        if not isinstance(self.interaction, bool):
            raise ValueError(
                f"ForecastParams.interaction must be True or False, got {self.interaction!r}"
            )
        if self.merge_evidence_clip >= 0.5:
            raise ValueError("ForecastParams.merge_evidence_clip must be below 0.5, got "
                             f"{self.merge_evidence_clip!r}")  # fmt: skip
        if self.conflict_probability > 1.0:
            raise ValueError("ForecastParams.conflict_probability must be at most 1, got "
                             f"{self.conflict_probability!r}")  # fmt: skip
        if self.horizon > 5.0 + 1e-9:
            raise ValueError(f"ForecastParams.horizon must be at most 5 s, got {self.horizon!r}")

    @property
    def steps(self) -> int:
        """Number of forecast steps."""
        return round(self.horizon / self.dt)


#: The forecaster before the interaction-aware model (each car alone, its own speed
#: factor, the old speed law and CHAMP's posterior at full strength): for comparisons,
#: ``scripts/evaluate_forecast.py``'s ``policy`` model, and the reference tests.
PREVIOUS_MODEL = ForecastParams(
    interaction=False, speed_tau=1.5, max_accel=2.0, merge_evidence_clip=1e-9, diverge_gap=0.0
)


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
        exit_signal: Likelihood ratio of "leaves at the next exit" over "stays on" from
            the car's turn indicator (:func:`predictor.indicators.exit_likelihood_ratio`),
            if indicators are sensed; used on the ring.
        exit_arm: The arm the car will leave by, when it is known (the ego's own route):
            its hypotheses are that route only.
        length: The car's length, m, if known (default ``ForecastParams.vehicle_length``):
            the gaps to the cars ahead and behind are between bumpers, and (with
            ``interaction``) its centre keeps to the chord between its bumpers, inside a
            curve.
        speed_factor: The driver's speed over the allowed speed, if known (default
            ``ForecastParams.speed_factor``; with ``interaction``).
    """

    entry_arm: int | None = None
    exits_passed: int = 0
    merge_probability: float | None = None
    exit_signal: float | None = None
    exit_arm: int | None = None
    length: float | None = None
    speed_factor: float | None = None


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
        prm = self.params
        t: FloatArray = prm.dt * np.arange(1, prm.steps + 1, dtype=np.float64)
        self._var_along: FloatArray = (0.5 * prm.accel_std * t**2) ** 2  # (H,), m^2
        self._var_across: FloatArray = prm.lateral_std**2 * np.minimum(t, 1.0)
        self._sim = np.array([prm.ds, 1.0 / prm.ds, prm.dt, prm.lookahead_time,
                              prm.lookahead_min, prm.speed_tau, prm.max_accel,
                              prm.max_decel, prm.vehicle_length, prm.min_gap,
                              prm.time_headway, prm.critical_gap, prm.comfort_decel,
                              prm.conflict_probability, prm.speed_factor,
                              prm.merge_evidence_clip])  # fmt: skip
        self._tables()

    # ------------------------------------------------------------------ lane tables
    def _tables(self) -> None:
        """Per-lane tables of the hypothesis kernel (lanes in the order of ``road.lanes``).

        Route tables are filled lazily, lane by lane, the first time a car is matched to a
        lane (:meth:`_prepare`).
        """
        road = self.road
        self._matcher = LaneMatcher(road)
        self._lane_ids = list(road.lanes)
        self._lane_index = {lid: i for i, lid in enumerate(self._lane_ids)}
        kinds = {"approach": _APPROACH, "entry_connection": _APPROACH, "ring": _RING,
                 "ring_connection": _RING}  # fmt: skip
        n = len(self._lane_ids)
        self._kind = np.empty(n, dtype=np.intp)
        self._raw_kind = np.array([_RAW_KINDS.index(road.lane(lid).kind)
                                   if road.lane(lid).kind in _RAW_KINDS else len(_RAW_KINDS)
                                   for lid in self._lane_ids], dtype=np.intp)  # fmt: skip
        self._lane_arm = np.empty(n, dtype=np.intp)
        self._next_exit = np.empty(n, dtype=np.intp)
        self._lane_len = np.empty(n)
        self._chain_found = np.zeros(n, dtype=np.bool_)
        offsets, lengths = [0], []
        for i, lid in enumerate(self._lane_ids):
            lane = road.lane(lid)
            self._kind[i] = kinds.get(lane.kind, _OTHER)
            self._lane_arm[i] = _NONE if lane.arm is None else lane.arm
            nxt = self._next_exit_arm(lid)
            self._next_exit[i] = _NONE if nxt is None else nxt
            self._lane_len[i] = lane.length
            chain, found = self._exit_chain(lid)
            lengths += chain
            offsets.append(len(lengths))
            self._chain_found[i] = found
        self._anchor_pred, self._anchor_reach = self._diverges()
        self._leaves = np.isin(self._raw_kind, [_RAW_KINDS.index("exit_connection"),
                                                _RAW_KINDS.index("exit")])  # fmt: skip
        self._chain_off = np.array(offsets, dtype=np.intp)
        self._chain_len = np.array(lengths, dtype=np.float64)
        self._dests = np.array([a.index for a in road.arms if a.exit_edges], dtype=np.intp)
        self._has_exit = np.array([bool(a.exit_edges) for a in road.arms], dtype=np.bool_)
        cols = max([a.index for a in road.arms] + [int(self._lane_arm.max(initial=-1))]) + 2
        # route of (lane, column): column 0 is "no exit arm" (stay on the ring, or keep a
        # lane without an arm), column a + 1 leaves by arm a; -1 until prepared
        self._route_of = np.full((n, cols), -1, dtype=np.intp)
        self._ready = np.zeros(n, dtype=np.bool_)
        self._route_list: list[FloatArray] = []
        # per route: its lanes (indices; -1 beyond the map) and the arc length at which
        # each begins, m (the route's arc length runs from the start of its first lane)
        self._lanes_list: list[list[tuple[int, float]]] = []
        self._route_lanes: dict[tuple[str, int | None], list[tuple[int, float]]] = {}
        self._last_lanes: list[tuple[str, float]] = []
        self._rl_off = np.zeros(1, dtype=np.intp)
        self._rl_lane = np.zeros(0, dtype=np.intp)
        self._rl_u = np.zeros(0)
        self._route_pos = np.zeros((0, n), dtype=np.intp)
        self._flat: FloatArray = np.zeros((0, 3))
        self._rstart = np.zeros(0, dtype=np.intp)
        self._rlen = np.zeros(0, dtype=np.intp)
        self._names = {_STAY: "stay", _LANE_KEEP: "lane_keep"}
        self._names |= {a.index: f"exit {a.index}" for a in road.arms}

    def _diverges(self) -> tuple[IntArray, FloatArray]:
        """Per lane: the ring lane it branches off (-1 none) and how far it stays close, m.

        A lane is a branch when it is the first lane after a ring lane (a junction lane,
        or the next lane on maps without them) and that ring lane has other first lanes
        too. Its reach is the arc position where its centreline gets more than
        ``diverge_gap`` from every other branch's (its length if it never does).
        """
        n = len(self._lane_ids)
        pred = np.full(n, _NONE, dtype=np.intp)
        reach = np.zeros(n)
        firsts: dict[str, set[str]] = {}
        preds: dict[str, set[str]] = {}
        for c in self.road.connections:
            first = c.via[0] if c.via else c.to_lane
            firsts.setdefault(c.from_lane, set()).add(first)
            preds.setdefault(first, set()).add(c.from_lane)
        gap = self.params.diverge_gap
        for p, branches in firsts.items():
            ip = self._lane_index.get(p)
            if ip is None or self._kind[ip] != _RING or len(branches) < 2:
                continue
            for b in branches:
                ib = self._lane_index.get(b)
                if ib is None or len(preds[b]) != 1:
                    continue
                shape = self.road.lane(b).shape
                u = np.r_[0.0, np.cumsum(np.hypot(*np.diff(shape, axis=0).T))]
                s = np.arange(0.0, u[-1], 0.25)
                pts = np.column_stack([np.interp(s, u, shape[:, 0]), np.interp(s, u, shape[:, 1])])
                dist = np.min([_polyline_distance(pts, self.road.lane(o).shape)
                               for o in branches if o != b], axis=0)  # fmt: skip
                far = np.flatnonzero(dist > gap)
                pred[ib] = ip
                reach[ib] = s[far[0]] if far.size else u[-1]
        return pred, reach

    def _anchor(
        self, lanes: IntArray, along: FloatArray, passed: IntArray
    ) -> tuple[IntArray, FloatArray, IntArray]:
        """Lanes, arc positions and exits passed, cars at the start of a ring branch moved back.

        A car matched to a branch that stays on the ring, within that branch's reach
        (:meth:`_diverges`), is forecast from the ring lane before the split (its arc
        position there: that lane's length plus the one on the branch), so that its
        hypotheses are every branch's, with the exit's probability of the ring lane. On
        the ring connection it had that junction's exit counted as passed (as
        :class:`~predictor.stack.PredictionStack` counts), which it has not on the lane
        before. A car matched to a leaving branch keeps it: the map-aided tracker moves
        a car's match off the ring only on evidence. Measured (paper scenario, 300 s,
        paper noise, every frame): of the cars matched to the ring branch in its first
        2 m, 50-55% left there, 28% at 2-3 m, 13% at 3-4 m, none beyond; of those matched
        to the exit branch 69-79% left in its first 2 m, 96-100% beyond.
        """
        if lanes.size and int(lanes.min()) < 0:
            raise ValueError("forecast: a lane index is negative")
        if self.params.diverge_gap == 0.0:
            return lanes, along, passed
        pred = self._anchor_pred[lanes]
        back = (pred >= 0) & (along < self._anchor_reach[lanes]) & ~self._leaves[lanes]
        if not back.any():
            return lanes, along, passed
        on_ring = back & (self._raw_kind[lanes] == _K_RING_CONNECTION)
        passed = np.where(on_ring, np.maximum(passed - 1, 0), passed)
        along = np.where(back, along + self._lane_len[np.maximum(pred, 0)], along)
        return np.where(back, pred, lanes), along, passed

    def _prepare(self, lanes: IntArray) -> None:
        """Build the routes of every lane in ``lanes`` (lane indices) not built yet."""
        if lanes.size and int(lanes.min()) < 0:
            raise ValueError("forecast: a lane index is negative")
        ready = self._ready[lanes]
        if bool(ready.all()):
            return
        for lane in np.unique(lanes[~ready]).tolist():
            kind, arm = int(self._kind[lane]), int(self._lane_arm[lane])
            if kind == _APPROACH:
                arms = self._dests.tolist()
            elif kind == _RING:
                nxt = int(self._next_exit[lane])
                arms = [_NONE] if nxt == _NONE else [nxt, _NONE]
            else:
                arms = [arm]
            for a in arms:
                exit_arm = None if a == _NONE else a
                route = self._cached_route(self._lane_ids[lane], exit_arm)
                self._route_of[lane, a + 1] = len(self._route_list)
                self._route_list.append(route)
                self._lanes_list.append(self._route_lanes[(self._lane_ids[lane], exit_arm)])
            self._ready[lane] = True
        self._flat = np.ascontiguousarray(np.concatenate(self._route_list))
        self._rlen = np.array([len(r) for r in self._route_list], dtype=np.intp)
        self._rstart = np.concatenate([[0], np.cumsum(self._rlen)[:-1]]).astype(np.intp)
        counts = [len(x) for x in self._lanes_list]
        self._rl_off = np.concatenate([[0], np.cumsum(counts)]).astype(np.intp)
        self._rl_lane = np.array([ln for x in self._lanes_list for ln, _ in x], dtype=np.intp)
        self._rl_u = np.array([u for x in self._lanes_list for _, u in x], dtype=np.float64)
        # where each lane first comes on each route (its entry's row in rl_*; -1: not on it)
        pos = np.full((len(self._lanes_list), len(self._lane_ids)), -1, dtype=np.intp)
        for q in range(len(self._lanes_list)):
            for e in range(int(self._rl_off[q + 1]) - 1, int(self._rl_off[q]) - 1, -1):
                if self._rl_lane[e] >= 0:
                    pos[q, self._rl_lane[e]] = e
        self._route_pos = pos

    def _lane_match(
        self,
        states: FloatArray,
        match: tuple[IntArray, FloatArray] | None,
    ) -> tuple[IntArray, FloatArray]:
        """Lane indices (N,) and arc positions (N,) m of the cars (``match`` if given)."""
        n = len(states)
        if match is not None:
            lanes = np.asarray(match[0], dtype=np.intp).reshape(-1)
            along = np.asarray(match[1], dtype=np.float64).reshape(-1)
            if len(lanes) != n or len(along) != n:
                raise ValueError(f"{n} states but a match of {len(lanes)} lanes")
            return lanes, along
        lanes, _, along = self._matcher.match(states[:, :2], states[:, 2], self.params.max_angle)
        return lanes, along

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
        car may drive at each point (m/s, NaN without speed limits in the map). The
        probabilities are those of :meth:`forecast` before normalisation, in the order the
        hypotheses are listed (not sorted).

        ``match`` is the car's lane and arc position on it, if already known.
        """
        xy = np.asarray(xy, dtype=np.float64)
        if match is None:
            lanes, _, along = self._matcher.match(
                xy[None], np.array([heading]), self.params.max_angle
            )
        else:
            lanes = np.array([self._lane_index[match[0]]], dtype=np.intp)
            along = np.array([float(match[1])])
        entry, passed, merge, signal, known = _context_arrays([context])
        lanes, along, passed = self._anchor(lanes, along, passed)
        s = float(along[0])
        self._prepare(lanes)
        _, code, arm, col, prob = _hypotheses(
            lanes, along, entry, passed, merge, signal, known, self._kind, self._lane_arm,
            self._next_exit, self._lane_len, self._chain_off, self._chain_len,
            self._chain_found, self._dests, self._has_exit, self.params.merge_evidence_reach,
            self.params.merge_evidence_clip,
        )  # fmt: skip
        result = []
        for c, a, q, p in zip(
            code.tolist(), arm.tolist(), col.tolist(), prob.tolist(), strict=True
        ):
            route = self._route_list[int(self._route_of[lanes[0], q])]
            first = min(int(s / self.params.ds) + 1, len(route) - 1)
            head = np.array([[xy[0], xy[1], route[first, 2]]])
            name = self._names[c]
            result.append(
                (name, None if a == _NONE else a, p, np.concatenate([head, route[first:]]))
            )
        return result

    def _route_table(
        self,
        states: FloatArray,
        contexts: Sequence[CarContext] | None,
        match: tuple[IntArray, FloatArray] | None,
    ) -> tuple[IntArray, FloatArray, IntArray, IntArray, FloatArray]:
        """Lanes and arc positions of the cars, and their hypotheses' routes.

        Returns lanes (N,), along (N,), offsets (N + 1,), per hypothesis (most likely
        first per car) its route index and probability.
        """
        states = np.ascontiguousarray(states, dtype=np.float64).reshape(-1, 5)
        n = len(states)
        if contexts is None:
            contexts = [CarContext()] * n
        if len(contexts) != n:
            raise ValueError(f"{n} states but {len(contexts)} contexts")
        lanes, along = self._lane_match(states, match)
        entry, passed, merge, signal, known = _context_arrays(contexts)
        lanes, along, passed = self._anchor(lanes, along, passed)
        self._prepare(lanes)
        offsets, _, _, col, prob = _hypotheses(
            lanes, along, entry, passed, merge, signal, known, self._kind, self._lane_arm,
            self._next_exit, self._lane_len, self._chain_off, self._chain_len,
            self._chain_found, self._dests, self._has_exit, self.params.merge_evidence_reach,
            self.params.merge_evidence_clip,
        )  # fmt: skip
        order, norm = _rank(offsets, prob)
        car = np.repeat(np.arange(n), np.diff(offsets))
        routes = self._route_of[lanes[car], col[order]]
        return lanes, along, offsets, routes, norm

    def merge_lane(self, state: FloatArray, context: CarContext | None = None) -> str | None:
        """The ring lane where a car's entry joins the ring, on its most likely route.

        None once the car is past its entry (on an entry connection, the ring or an exit)
        or on a route that does not enter the ring.
        """
        _, _, offsets, routes, _ = self._route_table(
            np.asarray(state).reshape(1, 5), None if context is None else [context], None
        )
        q = int(routes[offsets[0]])
        lo, hi = int(self._rl_off[q]), int(self._rl_off[q + 1])
        kinds = [int(self._raw_kind[ln]) if ln >= 0 else -1 for ln in self._rl_lane[lo:hi]]
        if kinds[0] != _K_APPROACH:
            return None
        for e in range(1, len(kinds)):
            if kinds[e] in (_K_RING, _K_RING_CONNECTION):
                return self._lane_ids[int(self._rl_lane[lo + e])]
            if kinds[e] not in (_K_APPROACH, _K_ENTRY):
                return None
        return None

    def reach_probability(
        self,
        states: FloatArray,
        lane_id: str,
        contexts: Sequence[CarContext] | None = None,
        within: float = 60.0,
        match: tuple[IntArray, FloatArray] | None = None,
    ) -> FloatArray:
        """P(each car's route reaches the start of ``lane_id`` within ``within`` m ahead).

        The sum of the probabilities of the car's hypotheses whose route enters the lane
        less than ``within`` m (of route) from the car; a car already on it has passed its
        start. With ``lane_id`` the ring lane of the ego's merge (:meth:`merge_lane`),
        ``1 -`` this is the probability that the car leaves (or is past, or far) before
        the ego's entry: the neighbour intent of the environment's observation.
        """
        if lane_id not in self._lane_index:
            raise ValueError(f"reach_probability: no lane {lane_id!r} in the map")
        target = self._lane_index[lane_id]
        lanes, along, offsets, routes, prob = self._route_table(states, contexts, match)
        out = np.zeros(len(lanes))
        for i in range(len(lanes)):
            for r in range(int(offsets[i]), int(offsets[i + 1])):
                e = int(self._route_pos[routes[r], target])
                if e > int(self._rl_off[routes[r]]) and self._rl_u[e] - along[i] <= within:
                    out[i] += prob[r]
        return out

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
            self._route_lanes[key] = [
                (self._lane_index.get(lid, _NONE), u) for lid, u in self._last_lanes
            ]
            xy, vmax = self._resample(pts, limits)
            if self.params.interaction:
                # a limit binds from where the car's front bumper reaches its lane (as in
                # SUMO, whose vehicle position is the front bumper): half a length before
                # the lane begins for the car's centre
                shift = round(0.5 * self.params.vehicle_length / self.params.ds)
                vmax = np.concatenate([vmax[shift:], np.repeat(vmax[-1:], shift)])
            allow = vmax.copy()
            two_b_ds = 2.0 * self.params.comfort_decel * self.params.ds
            for i in range(len(allow) - 2, -1, -1):
                allow[i] = min(allow[i], math.sqrt(allow[i + 1] ** 2 + two_b_ds))
            route = np.column_stack([xy, allow])
            self._routes[key] = route
        return route

    def _exit_chain(self, lane_id: str) -> tuple[list[float], bool]:
        """Lengths (m) of the lanes after ``lane_id`` up to the next one with an exit.

        The distance from arc position ``s`` on the lane to the next exit is the lane's
        length minus ``s`` plus these lengths, added in this order (infinite when no exit
        is found: the second value is False).
        """
        lengths: list[float] = []
        cur, guard = lane_id, 0
        while guard < 64:
            guard += 1
            if any(kind == "exit_connection" for kind, _, _ in self._next.get(cur, [])):
                return lengths, True
            nxt = self._continue.get(cur)
            if nxt is None:
                ring = [(t, v) for k, t, v in self._next.get(cur, []) if k == "ring_connection"]
                if not ring:
                    return lengths, False
                to_lane, via = ring[0]
                nxt = via[0] if via else to_lane
            cur = nxt
            lengths.append(self.road.lane(cur).length)
        return lengths, False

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
        # the lanes along the route and the arc length (from s) at which each begins
        self._last_lanes = [(lane_id, -max(s, 0.0))]
        start = float(cum[-1]) - max(s, 0.0)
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
            seg_len = float(np.sum(np.hypot(*np.diff(shape, axis=0).T)))
            total += seg_len
            self._last_lanes.append((nxt, start))
            start += seg_len
            cur = nxt
        ahead = [p for p in pts if len(p)]
        last = self.road.lane(cur).shape
        d = last[-1] - last[-2]  # straight on along the last lane's last segment
        d = d / max(float(np.hypot(*d)), 1e-9)
        end = ahead[-1][-1] if ahead else last[-1]
        tail = end + max(length - total, 5.0) * d
        self._last_lanes.append(("", start))  # straight on beyond the map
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
        match: tuple[IntArray, FloatArray] | None = None,
        targets: IntArray | None = None,
    ) -> list[list[Hypothesis]]:
        """Hypotheses of every car (or of ``targets``), the cars forecast as one scene.

        Args:
            states: (N, 5) UKF states ``[x m, y m, theta rad, v m/s, omega rad/s]``.
            covs: (N, 5, 5) their covariances.
            contexts: Per car, what is known beyond the state (default: nothing).
            match: The cars' lanes, if already known: (N,) indices into
                ``list(road.lanes)`` and (N,) arc positions on them, m, as
                :meth:`RoadMap.nearest_lane` gives them with ``params.max_angle``
                (default: matched here). Only the policy model uses it.
            targets: Indices of the cars whose hypotheses are wanted (default: all).
                With ``params.interaction`` every car is traffic to the others (a
                leader to follow, a ring car to yield to), targets or not: pass the
                whole scene, e.g. the ego with its known route (``CarContext.exit_arm``).

        Returns:
            Per car (of ``targets``, in their order), its hypotheses (probabilities
            summing to 1), most likely first.
        """
        states = np.ascontiguousarray(states, dtype=np.float64).reshape(-1, 5)
        covs = np.ascontiguousarray(covs, dtype=np.float64).reshape(-1, 5, 5)
        n = len(states)
        if n == 0:
            return []
        if not np.isfinite(states).all():
            raise ValueError("forecast: a state is not finite")
        if len(covs) != n:
            raise ValueError(f"{n} states but {len(covs)} covariances")
        if contexts is not None and len(contexts) != n:
            raise ValueError(f"{n} states but {len(contexts)} contexts")
        if targets is None:
            wanted = np.arange(n, dtype=np.intp)
        else:
            wanted = np.asarray(targets, dtype=np.intp).reshape(-1)
            if wanted.size and (int(wanted.min()) < 0 or int(wanted.max()) >= n):
                raise ValueError(f"forecast: a target index is outside the {n} cars")
        prm = self.params
        if self.model != "policy":
            mean, cov = _forecast_ctrv(
                states[wanted], covs[wanted], self.model == "ctrv", self._wm, self._wc,
                self._var_along, self._var_across, prm.dt, prm.steps,
            )  # fmt: skip
            name = self.model
            return [[Hypothesis(name, None, 1.0, m, c)] for m, c in zip(mean, cov, strict=True)]
        if contexts is None:
            entry = np.full(n, _NONE, dtype=np.intp)
            passed = np.zeros(n, dtype=np.intp)
            merge = np.full(n, np.nan)
            signal = np.full(n, np.nan)
            known = np.full(n, _NONE, dtype=np.intp)
        else:
            entry, passed, merge, signal, known = _context_arrays(contexts)
        lengths = np.full(n, prm.vehicle_length)
        factors = np.full(n, np.nan)
        for i, c in enumerate(contexts or ()):
            if c.length is not None:
                if not (math.isfinite(c.length) and c.length > 0):
                    raise ValueError(f"forecast: car {i}'s length must be > 0 m, got {c.length!r}")
                lengths[i] = c.length
            if c.speed_factor is not None:
                factors[i] = c.speed_factor
        lanes, along = self._lane_match(states, match)
        lanes, along, passed = self._anchor(lanes, along, passed)
        self._prepare(lanes)
        target = np.zeros(n, dtype=np.bool_)
        target[wanted] = True
        offsets, code, arm, prob, mean, cov = _forecast_policy(
            states, covs, lanes, along, entry, passed, merge, signal, known, lengths, factors,
            target,
            self._kind, self._lane_arm, self._next_exit, self._lane_len, self._chain_off,
            self._chain_len, self._chain_found, self._dests, self._has_exit,
            prm.merge_evidence_reach, self._route_of, self._rstart, self._rlen, self._flat,
            self._rl_off, self._rl_lane, self._rl_u, self._route_pos, self._raw_kind,
            prm.interaction,
            self._wm, self._wc, self._var_along, self._var_across, self._sim, prm.steps,
        )  # fmt: skip
        names = self._names
        bounds = offsets.tolist()
        out = []
        codes, arms, probs = code.tolist(), arm.tolist(), prob.tolist()
        for i in wanted.tolist():
            out.append([
                Hypothesis(names[codes[r]], None if arms[r] == _NONE else arms[r], probs[r],
                           mean[r], cov[r])
                for r in range(bounds[i], bounds[i + 1])
            ])  # fmt: skip
        return out


def _polyline_distance(points: FloatArray, shape: FloatArray) -> FloatArray:
    """Distance of each of ``points`` (M, 2) to the polyline ``shape`` (K, 2), m."""
    a, b = shape[:-1], shape[1:]
    ab = b - a
    w = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("mkd,kd->mk", w, ab) / np.maximum(np.einsum("kd,kd->k", ab, ab), 1e-12),
                0.0, 1.0)  # fmt: skip
    d = w - t[..., None] * ab[None, :, :]
    out: FloatArray = np.sqrt(np.min(np.einsum("mkd,mkd->mk", d, d), axis=1))
    return out


_NONE = -1  # "no arm" in the integer tables
# lane kinds of the interaction tables (road.lanes' kinds; anything else is "other")
_RAW_KINDS = ("approach", "entry_connection", "ring", "ring_connection", "exit_connection",
              "exit")  # fmt: skip
_K_APPROACH, _K_ENTRY, _K_RING, _K_RING_CONNECTION = 0, 1, 2, 3
_STAY = -1  # hypothesis codes: an exit arm's index, or one of these
_LANE_KEEP = -2
_APPROACH, _RING, _OTHER = 0, 1, 2  # lane kinds of the hypothesis kernel


def _context_arrays(
    contexts: Sequence[CarContext],
) -> tuple[IntArray, IntArray, FloatArray, FloatArray, IntArray]:
    """The contexts as arrays.

    Entry arms (N,; -1 unknown), exits passed (N,), merge posteriors (N,; NaN unknown),
    indicator likelihood ratios (N,; NaN unknown) and known exit arms (N,; -1 unknown).
    """
    n = len(contexts)
    entry = np.fromiter(
        (_NONE if c.entry_arm is None else c.entry_arm for c in contexts), np.intp, n
    )
    passed = np.fromiter((c.exits_passed for c in contexts), np.intp, n)
    merge = np.fromiter(
        (math.nan if c.merge_probability is None else c.merge_probability for c in contexts),
        np.float64,
        n,
    )
    signal = np.fromiter(
        (math.nan if c.exit_signal is None else c.exit_signal for c in contexts), np.float64, n
    )
    known = np.fromiter((_NONE if c.exit_arm is None else c.exit_arm for c in contexts), np.intp, n)
    return entry, passed, merge, signal, known


# ---------------------------------------------------------------------- kernels
@njit
def _sigma_points(states: FloatArray, covs: FloatArray, dims: int) -> FloatArray:
    """Symmetric sigma points (N, 2 dims + 1, 5) over the first ``dims`` state components.

    Merwe's points with alpha 1, beta 0, kappa 0 (lambda 0): the state, and the state
    plus and minus each scaled eigenvector of ``dims`` times the covariance's leading
    block; speeds below zero are clipped to 0 m/s.
    """
    n = states.shape[0]
    sig = np.empty((n, 2 * dims + 1, 5))
    a = np.empty((dims, dims))
    for i in range(n):
        for p in range(dims):
            for q in range(dims):
                a[p, q] = 0.5 * (covs[i, p, q] + covs[i, q, p]) * dims
        w, v = np.linalg.eigh(a)
        for j in range(2 * dims + 1):
            sig[i, j, :] = states[i, :]
        for j in range(dims):
            root = math.sqrt(_max(w[j], 0.0))
            for p in range(dims):
                e = v[p, j] * root
                sig[i, 1 + j, p] += e
                sig[i, dims + 1 + j, p] -= e
        for j in range(2 * dims + 1):
            sig[i, j, 3] = _max(sig[i, j, 3], 0.0)
    return sig


@njit
def _max(a: float, b: float) -> float:
    """``np.maximum`` of two floats (NaN if either is)."""
    if a != a or b != b:
        return math.nan
    return a if a >= b else b


@njit
def _clip(a: float, lo: float, hi: float) -> float:
    """``np.clip`` of a float (NaN stays NaN)."""
    if a != a:
        return a
    return hi if a > hi else (lo if a < lo else a)


@njit
def _exit_probability(
    n_arms: int,
    entry: int,
    exit_arm: int,
    passed: int,
    merge: float,
    near: bool,
    signal: float,
    clip: float,
) -> float:
    """P(leave at ``exit_arm``): ``geometric_prior`` and the evidence.

    The prior's odds times the indicator's likelihood ratio ``signal`` (NaN: none), then
    ``ExitIntentModel.combine`` with CHAMP's merge posterior near the exit.
    """
    if entry == _NONE:
        p = 1.0 / max(n_arms - 1, 1)
    elif exit_arm == entry:
        p = 0.0  # no U-turns
    else:
        remaining = n_arms - 1 - passed
        p = 1.0 / remaining if remaining > 0 else 1.0
    if signal == signal and 0.0 < p < 1.0 and signal > 0.0:
        odds = p / (1.0 - p) * signal
        p = odds / (1.0 + odds)
    if merge == merge and near and 0.0 < p < 1.0:
        # CHAMP's merge posterior says whether the car is merging now: evidence about this
        # exit only where a merge into it can have begun. Its likelihood ratio replaces
        # CHAMP's prior of 0.5 for merge by p.
        eps = 1e-9
        m = min(max(merge, clip), 1 - clip)
        q = min(max(p, eps), 1 - eps)
        logit = math.log(q / (1 - q)) + math.log(m / (1 - m)) - math.log(0.5 / (1 - 0.5))
        p = 1.0 / (1.0 + math.exp(-logit))
    return p


@njit
def _hypotheses(
    lanes: IntArray,
    along: FloatArray,
    entry: IntArray,
    passed: IntArray,
    merge: FloatArray,
    signal: FloatArray,
    known: IntArray,
    kind: IntArray,
    lane_arm: IntArray,
    next_exit: IntArray,
    lane_len: FloatArray,
    chain_off: IntArray,
    chain_len: FloatArray,
    chain_found: BoolArray,
    dests: IntArray,
    has_exit: BoolArray,
    reach: float,
    clip: float,
) -> tuple[IntArray, IntArray, IntArray, IntArray, FloatArray]:
    """Every car's route hypotheses and their probabilities (before normalisation).

    Args:
        lanes: (N,) each car's lane (index into the lane tables).
        along: (N,) its arc position on the lane, m.
        entry: (N,) its entry arm (-1 unknown).
        passed: (N,) exits it has passed.
        merge: (N,) CHAMP's merge posterior (NaN unknown).
        signal: (N,) the indicator's likelihood ratio for the next exit (NaN unknown).
        known: (N,) the arm the car is known to leave by (-1 unknown).
        kind: (L,) lane kinds (approach, ring or other).
        lane_arm: (L,) each lane's arm (-1 none).
        next_exit: (L,) arm of the next exit along the ring (-1 none).
        lane_len: (L,) lane lengths, m.
        chain_off: (L + 1,) offsets into ``chain_len`` per lane.
        chain_len: Lengths (m) of the lanes after each lane up to its next exit.
        chain_found: (L,) whether that chain reaches an exit.
        dests: Arms with an exit, in arm order.
        has_exit: (A,) whether each arm has an exit.
        reach: ``ForecastParams.merge_evidence_reach``, m.
        clip: ``ForecastParams.merge_evidence_clip``.

    Returns:
        offsets (N + 1,): car i's hypotheses are rows ``offsets[i]:offsets[i + 1]``; per
        hypothesis its code (exit arm, -1 stay, -2 lane keep), exit arm (-1 none),
        route column (exit arm + 1; 0 without one) and probability.
    """
    n = lanes.shape[0]
    cap = n * max(dests.shape[0], 2)
    offsets = np.empty(n + 1, dtype=np.intp)
    code = np.empty(cap, dtype=np.intp)
    arm = np.empty(cap, dtype=np.intp)
    col = np.empty(cap, dtype=np.intp)
    prob = np.empty(cap)
    r = 0
    for i in range(n):
        offsets[i] = r
        lane = lanes[i]
        k = kind[lane]
        if k == _APPROACH:
            e = lane_arm[lane] if entry[i] == _NONE else entry[i]
            count = 0
            sure = False  # the known exit is one of the routes
            for d in dests:
                if d != e:
                    count += 1
                    sure = sure or d == known[i]
            p = 1.0 / count
            for d in dests:
                if d != e and (not sure or d == known[i]):
                    code[r], arm[r], col[r], prob[r] = d, d, d + 1, 1.0 if sure else p
                    r += 1
        elif k == _RING:
            nxt = next_exit[lane]
            p = 0.0
            if nxt != _NONE:
                near = False
                if chain_found[lane]:
                    dist = lane_len[lane] - along[i]
                    for c in range(chain_off[lane], chain_off[lane + 1]):
                        dist += chain_len[c]
                    near = _max(dist, 0.0) <= reach
                # the prior's arm count: the arms a car can leave by, plus its own entry
                # arm if that has no exit (geometric_prior leaves the entry arm out)
                n_arms = dests.shape[0]
                if entry[i] != _NONE and not has_exit[entry[i]]:
                    n_arms += 1
                if known[i] != _NONE:
                    p = 1.0 if known[i] == nxt else 0.0
                else:
                    p = _exit_probability(
                        n_arms, entry[i], nxt, passed[i], merge[i], near, signal[i], clip
                    )
                if p > 0:
                    code[r], arm[r], col[r], prob[r] = nxt, nxt, nxt + 1, p
                    r += 1
            if p < 1:
                code[r], arm[r], col[r], prob[r] = _STAY, _NONE, 0, 1.0 - p
                r += 1
        else:
            a = lane_arm[lane]
            code[r], arm[r], col[r], prob[r] = _LANE_KEEP, a, a + 1, 1.0
            r += 1
    offsets[n] = r
    return offsets, code[:r], arm[:r], col[:r], prob[:r]


@njit
def _rank(offsets: IntArray, prob: FloatArray) -> tuple[IntArray, FloatArray]:
    """Normalise each car's probabilities and order its hypotheses most likely first.

    Returns the order (R,) of the rows (a stable sort: ties keep their listed order) and
    the normalised probabilities (R,) in that order.
    """
    total_rows = prob.shape[0]
    order = np.empty(total_rows, dtype=np.intp)
    norm = np.empty(total_rows)
    for i in range(offsets.shape[0] - 1):
        lo, hi = offsets[i], offsets[i + 1]
        total = 0.0
        for k in range(lo, hi):
            total += prob[k]
        for k in range(lo, hi):  # insertion sort, descending
            p = prob[k] / total
            j = k
            while j > lo and norm[j - 1] < p:
                norm[j], order[j] = norm[j - 1], order[j - 1]
                j -= 1
            norm[j], order[j] = p, k
    return order, norm


@njit
def _cos_sin(h: float) -> tuple[float, float]:
    """``cos h`` and ``sin h``; for ``|h| <= 0.25`` by their Taylor series (error < 2e-16)."""
    if abs(h) > 0.25:
        return math.cos(h), math.sin(h)
    h2 = h * h
    c = 1.0 + h2 * (
        -1.0 / 2.0
        + h2
        * (
            1.0 / 24.0
            + h2
            * (
                -1.0 / 720.0
                + h2 * (1.0 / 40320.0 + h2 * (-1.0 / 3628800.0 + h2 * (1.0 / 479001600.0)))
            )
        )
    )
    s = h * (
        1.0
        + h2
        * (
            -1.0 / 6.0
            + h2
            * (
                1.0 / 120.0
                + h2 * (-1.0 / 5040.0 + h2 * (1.0 / 362880.0 + h2 * (-1.0 / 39916800.0)))
            )
        )
    )
    return c, s  # fmt: skip


@njit
def _ctrv_step(
    x: float, y: float, c: float, s: float, v: float, omega: float, dt: float
) -> tuple[float, float, float, float]:
    """One CTRV step (eqs. 7-8) from position ``x, y`` (m) and heading ``(c, s)`` (its cos, sin).

    The sinc is its series (relative error < 2e-8 for |omega dt| < 0.4); the heading
    turns by rotations, without angles. Returns the new position and heading.
    """
    half = 0.5 * omega * dt
    h2 = half * half
    dist = v * dt * (1.0 - h2 / 6.0 + h2 * h2 / 120.0)
    ch, sh = _cos_sin(half)
    cm, sm = c * ch - s * sh, s * ch + c * sh  # the heading at mid-step
    return x + dist * cm, y + dist * sm, cm * ch - sm * sh, sm * ch + cm * sh


@njit
def _moments(
    px: FloatArray,
    py: FloatArray,
    cos_heading: FloatArray,
    sin_heading: FloatArray,
    wm: FloatArray,
    wc: FloatArray,
    var_along: FloatArray,
    var_across: FloatArray,
    mean: FloatArray,
    cov: FloatArray,
) -> None:
    """Mean (H, 2) and covariance (H, 2, 2) of sigma-point positions ``px, py`` (S, H), m.

    The covariance adds the growth of future accelerations along the central point's
    heading (its cos and sin, (H,) each) and of lateral wandering across it
    (``var_along``, ``var_across``, (H,), m^2). Writes into ``mean`` and ``cov``.
    """
    s_count, h_count = px.shape
    for h in range(h_count):
        mx, my = 0.0, 0.0
        for j in range(s_count):
            mx += wm[j] * px[j, h]
            my += wm[j] * py[j, h]
        sxx, syy, sxy = 0.0, 0.0, 0.0
        for j in range(s_count):
            dx, dy = px[j, h] - mx, py[j, h] - my
            sxx += wc[j] * (dx * dx)
            syy += wc[j] * (dy * dy)
            sxy += wc[j] * (dx * dy)
        c, s = cos_heading[h], sin_heading[h]
        a, b = var_along[h], var_across[h]
        mean[h, 0], mean[h, 1] = mx, my
        cov[h, 0, 0] = a * c * c + b * s * s + sxx
        cov[h, 1, 1] = a * s * s + b * c * c + syy
        cov[h, 0, 1] = cov[h, 1, 0] = (a - b) * c * s + sxy


@njit
def _forecast_ctrv(
    states: FloatArray,
    covs: FloatArray,
    yaw_rate: bool,
    wm: FloatArray,
    wc: FloatArray,
    var_along: FloatArray,
    var_across: FloatArray,
    dt: float,
    steps: int,
) -> tuple[FloatArray, FloatArray]:
    """The baselines: every sigma point rolled by CTRV (``yaw_rate``) or at constant velocity.

    Returns per car the mean (N, H, 2) and covariance (N, H, 2, 2) of the positions, m.
    """
    n = states.shape[0]
    sig = _sigma_points(states, covs, 5)
    s_count = sig.shape[1]
    mean = np.empty((n, steps, 2))
    cov = np.empty((n, steps, 2, 2))
    px, py = np.empty((s_count, steps)), np.empty((s_count, steps))
    hc, hs = np.empty(steps), np.empty(steps)  # cos, sin of the central point's heading
    for i in range(n):
        for j in range(s_count):
            x, y, th, v = sig[i, j, 0], sig[i, j, 1], sig[i, j, 2], sig[i, j, 3]
            om = sig[i, j, 4] if yaw_rate else 0.0
            # constant speed and yaw rate: every step turns the heading by om dt
            half = 0.5 * om * dt
            h2 = half * half
            dist = v * dt * (1.0 - h2 / 6.0 + h2 * h2 / 120.0)
            ch, sh = math.cos(half), math.sin(half)
            cf, sf = math.cos(om * dt), math.sin(om * dt)
            c, s = math.cos(th), math.sin(th)
            for k in range(steps):
                x += dist * (c * ch - s * sh)  # at the mid-step heading
                y += dist * (s * ch + c * sh)
                c, s = c * cf - s * sf, s * cf + c * sf
                px[j, k], py[j, k] = x, y
                if j == 0:
                    hc[k], hs[k] = c, s
        _moments(px, py, hc, hs, wm, wc, var_along, var_across, mean[i], cov[i])
    return mean, cov


@njit
def _same_run(
    flat: FloatArray, bases: IntArray, lasts: IntArray, used: IntArray, lo: int, r: int
) -> int:
    """An earlier hypothesis (rows ``lo:r``) whose simulation hypothesis ``r`` would repeat.

    A simulation reads its path only up to point ``used`` (the farthest lookahead, before
    clipping to the path's last point); when another path has the same points (x, y and
    allowed speed) up to there, and neither path ends before it, every sigma point of
    both runs the same arithmetic, so the forecast is the same to the bit. Returns that
    row, or -1.
    """
    for t in range(lo, r):
        reach = used[t]
        if reach >= lasts[t] or reach >= lasts[r]:
            continue
        same = True
        for p in range(1, reach + 1):
            for col in range(3):
                a, b = flat[bases[t] + p, col], flat[bases[r] + p, col]
                if a != b and not (a != a and b != b):
                    same = False
                    break
            if not same:
                break
        if same:
            return t
    return -1


@njit
def _idm(
    v: float, v_lead: float, gap: float, a: float, b: float, headway: float, s0: float
) -> float:
    """IDM's interaction term ``a (1 - (s*/s)^2)``, bumper gap ``gap`` m to a car at ``v_lead``."""
    s = _max(gap, 0.1)
    star = s0 + _max(0.0, v * headway + v * (v - v_lead) / (2.0 * math.sqrt(a * b)))
    r = star / s
    return a * (1.0 - r * r)


@njit
def _locate(rl_lane: IntArray, rl_u: FloatArray, lo: int, hi: int, u: float) -> int:
    """Entry of a route's lane list (rows ``lo:hi``) that arc length ``u`` lies on."""
    e = lo
    while e + 1 < hi and rl_u[e + 1] <= u:
        e += 1
    return e


@njit
def _interaction_tables(
    n: int,
    offsets: IntArray,
    rq: IntArray,
    prob: FloatArray,
    along: FloatArray,
    speed: FloatArray,
    rl_off: IntArray,
    rl_lane: IntArray,
    rl_u: FloatArray,
    route_pos: IntArray,
    raw_kind: IntArray,
    horizon: float,
    conflict_p: float,
) -> tuple[FloatArray, FloatArray, IntArray, IntArray, IntArray, IntArray, FloatArray]:
    """Who can interact with whom: each car's yield line and merge, leader candidates, foes.

    Per car, from its most likely route (its routes share the way to the ring): the arc
    length of its yield line (the start of its entry connection; NaN when it has none
    ahead) and of its merge (the first ring lane after it). Per hypothesis row, the other
    cars whose routes, as far as they can drive in the horizon, share a lane with the
    row's route (leader candidates). Per car with a merge ahead, its foes: the cars that
    reach that ring lane from the ring with probability at least ``conflict_p`` (summed
    over their hypotheses), and the arc length of the lane's start on their routes.

    Returns yield_u (N,), merge_u (N,), cand_off (R + 1,), cand_car, foe_off (N + 1,),
    foe_car, foe_u.
    """
    n_rows = rq.shape[0]
    yield_u = np.full(n, np.nan)
    merge_u = np.full(n, np.nan)
    merge_lane = np.full(n, -1, dtype=np.intp)
    for i in range(n):
        q = rq[offsets[i]]
        # the merge: the first ring lane after an approach or entry lane; the yield line:
        # the start of the entry connection before it (the merge itself without one)
        lo = rl_off[q]
        start = math.nan  # where the run of entry connection lanes before the merge began
        for e in range(lo, rl_off[q + 1]):
            k = raw_kind[rl_lane[e]] if rl_lane[e] >= 0 else -1
            if k == _K_ENTRY:
                if start != start:
                    start = rl_u[e] if e > lo else -math.inf  # on it: past the line
            elif k == _K_RING or k == _K_RING_CONNECTION:
                if e > lo:
                    before = raw_kind[rl_lane[e - 1]]
                    if before == _K_APPROACH or before == _K_ENTRY:
                        merge_u[i], merge_lane[i] = rl_u[e], rl_lane[e]
                        yield_u[i] = rl_u[e] if start != start else start
                break
            elif k != _K_APPROACH:
                break
        if yield_u[i] == -math.inf:  # already past its yield line: it goes on
            yield_u[i] = math.nan
    # leader candidates per row
    cand_off = np.empty(n_rows + 1, dtype=np.intp)
    cap = 16 * n_rows + 16
    cand_car = np.empty(cap, dtype=np.intp)
    c = 0
    for i in range(n):
        for r in range(offsets[i], offsets[i + 1]):
            cand_off[r] = c
            q = rq[r]
            # where a leader can matter: ahead of the car, up to what it can drive in the
            # horizon (accelerating at ~2 m/s^2) plus IDM's reach (~40 m)
            lo, hi = along[i], along[i] + speed[i] * horizon + horizon * horizon + 40.0
            for j in range(n):
                if j == i:
                    continue
                qj = rq[offsets[j]]
                reach = along[j] + speed[j] * horizon + horizon * horizon
                hit = False
                for ej in range(rl_off[qj], rl_off[qj + 1] - 1):
                    if rl_u[ej] > reach:
                        break
                    lane = rl_lane[ej]
                    if lane < 0 or route_pos[q, lane] < 0:
                        continue
                    # the part of this lane that j can be on, in the row's arc length
                    e = route_pos[q, lane]
                    a = rl_u[e] + max(along[j], rl_u[ej]) - rl_u[ej]
                    b = rl_u[e] + min(reach, rl_u[ej + 1]) - rl_u[ej]
                    if b > lo and a < hi:
                        hit = True
                        break
                if hit:
                    if c >= cand_car.shape[0]:
                        grown = np.empty(2 * cand_car.shape[0], dtype=np.intp)
                        grown[:c] = cand_car[:c]
                        cand_car = grown
                    cand_car[c] = j
                    c += 1
    cand_off[n_rows] = c
    # foes of each car's merge
    foe_off = np.empty(n + 1, dtype=np.intp)
    foe_car = np.empty(n * n + 1, dtype=np.intp)
    foe_u = np.empty(n * n + 1)
    f = 0
    for i in range(n):
        foe_off[i] = f
        target = merge_lane[i]
        if target < 0:
            continue
        for j in range(n):
            if j == i:
                continue
            p, u_at = 0.0, math.nan
            for t in range(offsets[j], offsets[j + 1]):
                e = route_pos[rq[t], target]
                if e > rl_off[rq[t]]:
                    before = rl_lane[e - 1]
                    kb = raw_kind[before] if before >= 0 else -1
                    if kb == _K_RING or kb == _K_RING_CONNECTION:
                        p += prob[t]
                        u_at = rl_u[e]
            if p >= conflict_p and u_at == u_at:
                foe_car[f], foe_u[f] = j, u_at
                f += 1
    foe_off[n] = f
    return yield_u, merge_u, cand_off, cand_car[:c], foe_off, foe_car[:f], foe_u[:f]


@njit
def _limit_accel(
    u: float,
    v: float,
    k: int,
    i: int,
    lead_pos: FloatArray,
    lead_v: FloatArray,
    lead_len: FloatArray,
    c_lo: int,
    c_hi: int,
    foe_t: FloatArray,
    yield_u: float,
    merge_u: float,
    length: float,
    sim: FloatArray,
) -> float:
    """The interaction's limit on a car's acceleration at arc length ``u`` m, speed ``v`` m/s.

    IDM's interaction term behind the nearest leader ahead (candidates ``c_lo:c_hi``,
    their arc length on this route at step ``k``, NaN off it, speed and length), the gap
    between bumpers (the car's own ``length`` and the leader's), and, before the yield
    line, stopping at it unless the gap is accepted: the first foe reaches the merge
    (``foe_t[i, k]`` s from step k) at least ``critical_gap`` after the car, accelerating
    at ``max_accel``, has cleared it by its length. A car that could not stop there with
    ``max_decel`` goes on. ``inf`` when nothing limits it.
    """
    max_acc, max_dec = sim[6], sim[7]
    s0, headway, crit, b = sim[9], sim[10], sim[11], sim[12]
    acc = math.inf
    best, vl, half = math.inf, 0.0, 0.0
    for c in range(c_lo, c_hi):
        g = lead_pos[c, k] - u
        if g > 0.0 and g < best:
            best, vl, half = g, lead_v[c, k], 0.5 * (length + lead_len[c])
    if best < math.inf:
        acc = _idm(v, vl, best - half, max_acc, b, headway, s0)
    if yield_u == yield_u and u < yield_u:
        d = merge_u - u + length
        t_i = (math.sqrt(v * v + 2.0 * max_acc * d) - v) / max_acc
        if foe_t[i, k] < t_i + crit:
            stop = yield_u - u - 0.5 * length  # front bumper to the yield line, m
            # it goes on only if it would stop with its centre past the line
            if v * v <= 2.0 * max_dec * _max(stop + 0.5 * length, 0.01):
                acc = min(acc, _idm(v, 0.0, stop + s0, max_acc, b, headway, s0))
    return acc


@njit
def _same_leaders(
    cand_off: IntArray, cand_car: IntArray, lead_pos: FloatArray, t: int, r: int
) -> bool:
    """Whether rows ``t`` and ``r`` see the same leaders at the same places at every step."""
    n_t, n_r = cand_off[t + 1] - cand_off[t], cand_off[r + 1] - cand_off[r]
    if n_t != n_r:
        return False
    for m in range(n_t):
        a, b = cand_off[t] + m, cand_off[r] + m
        if cand_car[a] != cand_car[b]:
            return False
        for k in range(lead_pos.shape[1]):
            x, y = lead_pos[a, k], lead_pos[b, k]
            if x != y and not (x != x and y != y):
                return False
    return True


@njit
def _forecast_policy(
    states: FloatArray,
    covs: FloatArray,
    lanes: IntArray,
    along: FloatArray,
    entry: IntArray,
    passed: IntArray,
    merge: FloatArray,
    signal: FloatArray,
    known: IntArray,
    lengths: FloatArray,
    factors: FloatArray,
    target: BoolArray,
    kind: IntArray,
    lane_arm: IntArray,
    next_exit: IntArray,
    lane_len: FloatArray,
    chain_off: IntArray,
    chain_len: FloatArray,
    chain_found: BoolArray,
    dests: IntArray,
    has_exit: BoolArray,
    reach: float,
    route_of: IntArray,
    rstart: IntArray,
    rlen: IntArray,
    flat: FloatArray,
    rl_off: IntArray,
    rl_lane: IntArray,
    rl_u: FloatArray,
    route_pos: IntArray,
    raw_kind: IntArray,
    interact: bool,
    wm: FloatArray,
    wc: FloatArray,
    var_along: FloatArray,
    var_across: FloatArray,
    sim: FloatArray,
    steps: int,
) -> tuple[IntArray, IntArray, IntArray, FloatArray, FloatArray, FloatArray]:
    """All cars' hypotheses, most likely first per car, each simulated over its route.

    Each (hypothesis, sigma point) is driven along the route from the car's position
    (``flat[rstart[q]:rstart[q] + rlen[q]]``: x m, y m, allowed speed m/s; the route
    starts at the point after the car's arc position): its speed relaxes toward the
    allowed speed times the driver's factor (its speed over the allowed speed at t0;
    only above 2 m/s and with known limits), and pure pursuit steers it to the route
    point one lookahead ahead. ``sim`` holds ds, 1 / ds, dt, lookahead time, lookahead
    minimum, speed time constant, largest acceleration and deceleration, then the
    interaction's vehicle length, minimum gap, time headway, critical gap, comfortable
    deceleration and conflict probability.

    With ``interact``, first every car's most likely hypothesis is simulated along its
    route, all cars together step by step (the scene: arc length and speed only), each
    limited by :func:`_limit_accel` against the others' scene state at that step; then
    every hypothesis x sigma point is limited the same way against the scene. Only the
    ``target`` cars' hypotheses are simulated (the others' rows are left unset). A
    hypothesis that would repeat an earlier one of the same car bit for bit
    (:func:`_same_run`, and with ``interact`` the same leaders at the same places,
    :func:`_same_leaders`) takes its forecast.

    Returns:
        offsets (N + 1,), per hypothesis (R,) its code, exit arm and probability, and its
        position mean (R, H, 2) m and covariance (R, H, 2, 2) m^2.
    """
    ds, inv_ds, dt, look_t, look_min = sim[0], sim[1], sim[2], sim[3], sim[4]
    inv_tau, max_acc, max_dec = 1.0 / sim[5], sim[6], sim[7]
    n = lanes.shape[0]
    sig = _sigma_points(states, covs, 4)
    offsets, code_raw, arm_raw, col_raw, prob_raw = _hypotheses(
        lanes, along, entry, passed, merge, signal, known, kind, lane_arm, next_exit, lane_len,
        chain_off, chain_len, chain_found, dests, has_exit, reach, sim[15],
    )  # fmt: skip
    order, prob = _rank(offsets, prob_raw)
    n_hyp = order.shape[0]
    s_count = sig.shape[1]
    code = np.empty(n_hyp, dtype=np.intp)
    arm = np.empty(n_hyp, dtype=np.intp)
    mean = np.empty((n_hyp, steps, 2))
    cov = np.empty((n_hyp, steps, 2, 2))
    # per hypothesis: its route, the flat index before its path, its last path point
    rq = np.empty(n_hyp, dtype=np.intp)
    bases, lasts = np.empty(n_hyp, dtype=np.intp), np.empty(n_hyp, dtype=np.intp)
    for i in range(n):
        for r in range(offsets[i], offsets[i + 1]):
            src = order[r]
            code[r], arm[r] = code_raw[src], arm_raw[src]
            q = route_of[lanes[i], col_raw[src]]
            m = rlen[q]
            first = min(int(along[i] / ds) + 1, m - 1)
            # the path: the car's position, then route points first .. m - 1
            rq[r], bases[r], lasts[r] = q, rstart[q] + first - 1, m - first
    # ------------------------------------------------------------------ the scene
    n_cand = 0
    cand_off = np.zeros(n_hyp + 1, dtype=np.intp)
    cand_car = np.zeros(0, dtype=np.intp)
    yield_u = np.full(n, np.nan)
    merge_u = np.full(n, np.nan)
    foe_t = np.full((n, steps + 1), math.inf)
    lead_pos = np.zeros((0, steps + 1))
    lead_v = np.zeros((0, steps + 1))
    cand_len = np.zeros(0)
    if interact and n > 1:
        yield_u, merge_u, cand_off, cand_car, foe_off, foe_car, foe_u = _interaction_tables(
            n, offsets, rq, prob, along, states[:, 3], rl_off, rl_lane, rl_u, route_pos,
            raw_kind, steps * dt, sim[13],
        )  # fmt: skip
        n_cand = cand_car.shape[0]
        cand_len = np.empty(n_cand)
        for cc in range(n_cand):
            cand_len[cc] = lengths[cand_car[cc]]
        sc_u = np.empty((n, steps + 1))
        sc_v = np.empty((n, steps + 1))
        sc_lane = np.empty((n, steps + 1), dtype=np.intp)
        sc_s = np.empty((n, steps + 1))
        ent = np.empty(n, dtype=np.intp)
        fac = np.empty(n)
        free = np.empty(n, dtype=np.bool_)
        for i in range(n):
            q = rq[offsets[i]]
            sc_u[i, 0], sc_v[i, 0] = along[i], _max(states[i, 3], 0.0)
            ent[i] = _locate(rl_lane, rl_u, rl_off[q], rl_off[q + 1], along[i])
            sc_lane[i, 0], sc_s[i, 0] = rl_lane[ent[i]], along[i] - rl_u[ent[i]]
            allow0 = flat[bases[offsets[i]] + 1, 2]
            free[i] = math.isfinite(allow0)
            fac[i] = factors[i] if factors[i] == factors[i] else sim[14]
        pos_k = np.empty((n_cand, 1))
        vel_k = np.empty((n_cand, 1))
        for k in range(steps):
            # the others as they are at step k: candidates' arc lengths on each route
            for i in range(n):
                r = offsets[i]
                q = rq[r]
                for cc in range(cand_off[r], cand_off[r + 1]):
                    j = cand_car[cc]
                    pos_k[cc, 0], vel_k[cc, 0] = math.nan, sc_v[j, k]
                    lane = sc_lane[j, k]
                    if lane >= 0 and route_pos[q, lane] >= 0:
                        pos_k[cc, 0] = rl_u[route_pos[q, lane]] + sc_s[j, k]
                for f in range(foe_off[i], foe_off[i + 1]):
                    j = foe_car[f]
                    d = foe_u[f] - sc_u[j, k]
                    if d > 0.0:
                        foe_t[i, k] = min(foe_t[i, k], d / _max(sc_v[j, k], 0.5))
            for i in range(n):
                r = offsets[i]
                u, v = sc_u[i, k], sc_v[i, k]
                # without a speed limit the speed a car relaxes to is its own at t0 (IDM's
                # interaction term alone is up to max_accel where the leader is far)
                acc = math.inf if free[i] else (sc_v[i, 0] - v) * inv_tau
                if free[i]:
                    p = min(int((u - along[i]) * inv_ds), lasts[r])
                    here = flat[bases[r] + 1, 2] if p == 0 else flat[bases[r] + p, 2]
                    acc = (fac[i] * here - v) * inv_tau
                lim = _limit_accel(u, v, 0, i, pos_k, vel_k, cand_len, cand_off[r],
                                   cand_off[r + 1], foe_t[:, k:], yield_u[i], merge_u[i],
                                   lengths[i], sim)  # fmt: skip
                acc = min(acc, lim)
                if acc == math.inf:
                    acc = 0.0
                acc = _clip(acc, -max_dec, max_acc)
                v_new = _max(v + acc * dt, 0.0)
                sc_v[i, k + 1] = v_new
                sc_u[i, k + 1] = u + v_new * dt
            for i in range(n):
                q = rq[offsets[i]]
                ent[i] = _locate(rl_lane, rl_u, ent[i], rl_off[q + 1], sc_u[i, k + 1])
                sc_lane[i, k + 1] = rl_lane[ent[i]]
                sc_s[i, k + 1] = sc_u[i, k + 1] - rl_u[ent[i]]
        # the last step's foe times, and every candidate's place on each row's route
        for i in range(n):
            for f in range(foe_off[i], foe_off[i + 1]):
                j = foe_car[f]
                d = foe_u[f] - sc_u[j, steps]
                if d > 0.0:
                    foe_t[i, steps] = min(foe_t[i, steps], d / _max(sc_v[j, steps], 0.5))
        lead_pos = np.full((n_cand, steps + 1), math.nan)
        lead_v = np.empty((n_cand, steps + 1))
        for i in range(n):
            if not target[i]:
                continue
            for r in range(offsets[i], offsets[i + 1]):
                q = rq[r]
                for cc in range(cand_off[r], cand_off[r + 1]):
                    j = cand_car[cc]
                    for k in range(steps + 1):
                        lead_v[cc, k] = sc_v[j, k]
                        lane = sc_lane[j, k]
                        if lane >= 0 and route_pos[q, lane] >= 0:
                            lead_pos[cc, k] = rl_u[route_pos[q, lane]] + sc_s[j, k]
    # ------------------------------------------------------------------ every hypothesis
    px, py = np.empty((s_count, steps)), np.empty((s_count, steps))
    hc, hs = np.empty(steps), np.empty(steps)  # cos, sin of the central point's heading
    # per sigma point: position m, heading's cos and sin, speed m/s, arc length m, ...
    x, y, c, s = np.empty(s_count), np.empty(s_count), np.empty(s_count), np.empty(s_count)
    v, prog, factor = np.empty(s_count), np.empty(s_count), np.empty(s_count)
    known_limit = np.empty(s_count, dtype=np.bool_)
    reach_used = np.full(n_hyp, -1, dtype=np.intp)  # per hypothesis: farthest point used
    for i in range(n):
        if not target[i]:
            continue
        for r in range(offsets[i], offsets[i + 1]):
            base, last = bases[r], lasts[r]
            c_lo, c_hi = cand_off[r], cand_off[r + 1]
            twin = _same_run(flat, bases, lasts, reach_used, offsets[i], r)
            if twin >= 0 and not _same_leaders(cand_off, cand_car, lead_pos, twin, r):
                twin = -1
            if twin >= 0:  # the route differs from an earlier one only beyond what it used
                mean[r], cov[r], reach_used[r] = mean[twin], cov[twin], reach_used[twin]
                continue
            interacting = interact and (c_lo < c_hi or yield_u[i] == yield_u[i])
            allow0 = flat[base + 1, 2]
            limited = math.isfinite(allow0)
            used = 0  # the farthest path point looked at
            # with ``interact``: half the car's length in path points (its bumpers keep to
            # the path, its centre is on the chord between them: inside a curve)
            half = int(0.5 * lengths[i] * inv_ds + 0.5) if interact else 0
            for j in range(s_count):
                x[j], y[j], v[j] = sig[i, j, 0], sig[i, j, 1], sig[i, j, 3]
                c[j], s[j] = math.cos(sig[i, j, 2]), math.sin(sig[i, j, 2])  # of the heading
                # the driver's own speed relative to what the road allows (SUMO's
                # speedFactor); a car slower than 2 m/s (queued, yielding) keeps its speed
                # (with ``interact``: the drivers' mean factor, and every car drives on)
                known_limit[j] = limited and (v[j] > 2.0 or interact)
                if interact:
                    factor[j] = factors[i] if factors[i] == factors[i] else sim[14]
                else:
                    factor[j] = _clip(v[j] / (allow0 if limited else 1.0), 0.6, 1.4)
                prog[j] = 0.0  # arc length travelled along the route, m
            for k in range(steps):
                # the sigma points side by side: independent chains of work for the CPU
                for j in range(s_count):
                    vj, pj = v[j], prog[j]
                    if known_limit[j] or interacting:
                        # as in the scene pass: without a limit, toward its speed at t0
                        acc = math.inf if known_limit[j] else (sig[i, j, 3] - vj) * inv_tau
                        if known_limit[j]:
                            p = min(int(pj * inv_ds), last)
                            here = allow0 if p == 0 else flat[base + p, 2]
                            acc = (factor[j] * here - vj) * inv_tau
                        if interacting:
                            lim = _limit_accel(along[i] + pj, vj, k, i, lead_pos,
                                               lead_v, cand_len, c_lo, c_hi, foe_t,
                                               yield_u[i], merge_u[i], lengths[i],
                                               sim)  # fmt: skip
                            acc = min(acc, lim)
                        if acc != math.inf:
                            acc = _clip(acc, -max_dec, max_acc)
                            vj = _max(vj + acc * dt, 0.0)
                    look = _max(vj * look_t, look_min)
                    p = int((pj + look) * inv_ds)
                    if p < 0:  # NaN: a speed limit missing beyond the first point
                        raise ValueError("forecast: the speed became NaN along a route")
                    used = max(used, p + half)
                    p = min(p, last)
                    if p == 0:
                        dx, dy = states[i, 0] - x[j], states[i, 1] - y[j]
                    elif half == 0:
                        dx, dy = flat[base + p, 0] - x[j], flat[base + p, 1] - y[j]
                    else:  # where the centre is with both bumpers on the path (the chord)
                        pb, pf = max(p - half, 1), min(p + half, last)
                        dx = 0.5 * (flat[base + pb, 0] + flat[base + pf, 0]) - x[j]
                        dy = 0.5 * (flat[base + pb, 1] + flat[base + pf, 1]) - y[j]
                    # pure pursuit: sin of the angle from the heading to the lookahead point
                    # (omega = 2 v sin(alpha) / look, one division)
                    dist = math.sqrt(dx * dx + dy * dy)
                    if dist > 0.0:
                        omega = 2.0 * vj * (dy * c[j] - dx * s[j]) / (dist * look)
                    else:
                        omega = -2.0 * vj * s[j] / look
                    x[j], y[j], c[j], s[j] = _ctrv_step(x[j], y[j], c[j], s[j], vj, omega, dt)
                    prog[j] = pj + vj * dt
                    v[j] = vj
                    px[j, k], py[j, k] = x[j], y[j]
                hc[k], hs[k] = c[0], s[0]
            reach_used[r] = used
            _moments(px, py, hc, hs, wm, wc, var_along, var_across, mean[r], cov[r])
    return offsets, code, arm, prob, mean, cov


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


_TABLE_COLUMNS = ("track_id", "t0", "hypothesis", "probability", "time", "x", "y", "std_x",
                  "std_y", "cov_xy")  # fmt: skip


@dataclass(frozen=True)
class ForecastTable:
    """The rows of the ``forecast`` CSV as columns, R rows (positions m, times s).

    Iterating (or indexing) gives :class:`ForecastRow` objects; :meth:`csv_lines` formats
    the whole table at once, which is what the command line writes.

    Attributes:
        track_id: (R,) str.
        t0: (R,) time of the forecast's origin, s.
        hypothesis: (R,) str, the hypothesis' name.
        probability: (R,) its probability (those of one ``track_id, t0`` sum to 1).
        time: (R,) the forecast time, s.
        x: (R,) m.
        y: (R,) m.
        std_x: (R,) m.
        std_y: (R,) m.
        cov_xy: (R,) m^2.
    """

    track_id: NDArray[np.str_]
    t0: FloatArray
    hypothesis: NDArray[np.str_]
    probability: FloatArray
    time: FloatArray
    x: FloatArray
    y: FloatArray
    std_x: FloatArray
    std_y: FloatArray
    cov_xy: FloatArray

    def __len__(self) -> int:
        return len(self.t0)

    def __getitem__(self, i: int) -> ForecastRow:
        return ForecastRow(str(self.track_id[i]), float(self.t0[i]), str(self.hypothesis[i]),
                           *(float(getattr(self, c)[i]) for c in _TABLE_COLUMNS[3:]))  # fmt: skip

    def __iter__(self) -> Iterator[ForecastRow]:
        cols = [getattr(self, c).tolist() for c in _TABLE_COLUMNS]
        for values in zip(*cols, strict=True):
            yield ForecastRow(*values)

    def origins(self) -> int:
        """Number of distinct ``(track_id, t0)`` forecast origins."""
        if not len(self):
            return 0
        new = (self.track_id[1:] != self.track_id[:-1]) | (self.t0[1:] != self.t0[:-1])
        return 1 + int(np.count_nonzero(new))

    def csv_lines(self, spread: bool = False) -> list[str]:
        """The CSV lines, without the header and line ends.

        Columns ``track_id,t0,hypothesis,probability,time,x,y`` (t0 and time with 3
        decimals, probability 6, x and y 4), then with ``spread`` also
        ``std_x,std_y,cov_xy`` (4, 4 and 6 decimals).
        """
        fmt = "%s,%.3f,%s,%.6f,%.3f,%.4f,%.4f"
        names = list(_TABLE_COLUMNS[:7])
        if spread:
            fmt += ",%.4f,%.4f,%.6f"
            names += list(_TABLE_COLUMNS[7:])
        cols = [getattr(self, c).tolist() for c in names]
        return [fmt % row for row in zip(*cols, strict=True)]


def forecast_table(
    tracks: Tracks,
    road: RoadMap,
    *,
    params: ForecastParams | None = None,
    every: float = 1.0,
    model: Model = "policy",
    filtered: bool = True,
    map_aid: bool = True,
    filter_params: FilterParams | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ForecastTable:
    """Forecasts of every track every ``every`` seconds, from data up to each t0 (causal).

    The table goes through :meth:`PredictionStack.frames <predictor.stack.PredictionStack.frames>`:
    the measurements through the causal map-aided tracker (unless ``filtered`` is False:
    the input holds estimates or clean tracks, taken as they are; a missing ``speed`` or
    ``yaw_rate`` column is derived from the rows up to each one, see
    :func:`predictor.stack._table_states`), online
    CHAMP gives each car's merge posterior, and the entry arm and exits passed come from
    the lanes the estimates matched so far. A track's first forecast is at its first
    causal estimate (its ``init_samples``-th row when filtered), then every ``every`` s of
    its rows. ``map_aid=False`` runs the tracker without the map's lane pseudo
    -measurements; ``filter_params`` are the tracker's settings. Rows come track by
    track (in order of first appearance), then by t0.
    ``progress(done, total)`` is called after each frame.
    """
    from predictor.policies import ESTIMATE_RESIDUALS
    from predictor.stack import PredictionStack

    params = params or ForecastParams()
    if not (math.isfinite(every) and every > 0):
        raise ValueError(f"every must be a positive number of seconds, got {every!r}")
    dt = tracks.time_step()
    step = max(1, round(every / dt))
    stack = PredictionStack(road, dt, policy_params=ESTIMATE_RESIDUALS, forecast_params=params,
                            forecast_model=model, filtered=filtered,
                            map_aid=map_aid, filter_params=filter_params)  # fmt: skip
    # the tracker's first init_samples - 1 estimates are fitted after the fact: skip them
    first = stack.tracker.params.init_samples - 1 if stack.tracker is not None else 0
    pos = np.empty(len(tracks), dtype=np.intp)  # each row's place in its track
    order: dict[str, int] = {}
    for tid, idx in tracks.groups():
        pos[idx] = np.arange(len(idx))
        order[tid] = len(order)
    per_track: list[list[tuple[str, float, Hypothesis]]] = [[] for _ in order]
    for st in stack.frames(tracks, progress=progress, every_row=True):
        rows = st.car_rows
        p = np.where(rows >= 0, pos[rows], -1)
        sel = np.flatnonzero((p >= first) & ((p - first) % step == 0))
        if sel.size == 0:
            continue
        hyps = stack.forecast(st.frame, sel)
        for i, hy in zip(sel.tolist(), hyps, strict=True):
            tid = st.frame.ids[i]
            t0 = float(tracks.time[rows[i]])
            per_track[order[tid]] += [(tid, t0, h) for h in hy]
    flat = [item for items in per_track for item in items]
    h = params.steps
    offsets = (np.arange(h) + 1) * params.dt
    t0s = np.repeat(np.array([t0 for _, t0, _ in flat], dtype=np.float64), h)
    means = np.array([hy.mean for _, _, hy in flat]).reshape(-1, 2)
    covs = np.array([hy.cov for _, _, hy in flat]).reshape(-1, 2, 2)
    return ForecastTable(
        track_id=np.repeat(np.array([tid for tid, _, _ in flat], dtype=np.str_), h),
        t0=t0s,
        hypothesis=np.repeat(np.array([hy.name for _, _, hy in flat], dtype=np.str_), h),
        probability=np.repeat(np.array([hy.probability for _, _, hy in flat]), h),
        time=t0s + np.tile(offsets, len(flat)),
        x=means[:, 0].copy(),
        y=means[:, 1].copy(),
        std_x=np.sqrt(covs[:, 0, 0]),
        std_y=np.sqrt(covs[:, 1, 1]),
        cov_xy=covs[:, 0, 1].copy(),
    )
