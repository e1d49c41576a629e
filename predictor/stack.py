"""The prediction stack as one object: tracker -> CHAMP -> route context -> forecasts.

:class:`PredictionStack` is what an automated car runs on its sensor frames, and the one
loop that every user of the stack goes through (the environment's ``predicted`` mode,
``roundabout demo``, the causal paths of ``estimate``/``segment``/``forecast``, the
README's library example, the scripts). Given a road map, it takes one sensor frame at a
time (:meth:`PredictionStack.step`: track ids, measurements ``[x, y, theta]``, time) and
keeps, for every car:

- the tracker state (:class:`~predictor.tracker.Tracker`, the map-aided IMM of CTRV UKFs,
  batched over cars in compiled kernels);
- CHAMP's online posterior over its current policy
  (:class:`~predictor.champ.BatchChamp`: every car's candidate change points advanced in
  one compiled call per frame);
- its route context: the lane it is matched to (one compiled lane match per frame for
  all cars, shared by CHAMP and the forecaster), the arm it entered from (the first
  approach or entry lane it was matched to) and the exits it has passed on the ring, the
  inputs of the exit prior of :func:`predictor.exit_intent.geometric_prior`. Exits passed
  counts the ring junctions with an exit that the car stayed on the ring at: a junction
  counts once the car is matched to its ring junction lane, or to a ring lane after it,
  and not while it is matched to that junction's exit, and a junction is left behind
  only when the car is matched to another one (its own entry junction never counts, nor
  ring nodes without an exit: an entry-only arm's, or a node of no arm). The estimates' lane
  matches flicker where lanes overlap, at the fork of an exit and where an entry merges
  into the ring; counting every change of the matched lane's kind (the rule that suits
  ground-truth labels) put 2118 of 5202 ring samples one to three exits ahead on the
  paper scenario (600 s, paper noise); ``tests/test_stack.py`` checks this rule on
  noisy tracks of every route of the shipped maps;
- its driver's speed factor (how fast it drives over the speed limit where free,
  :mod:`predictor.speed_factor`): a posterior on a grid per car, updated with every
  measured frame on an approach, ring or exit lane with a known limit, one compiled call
  for all cars; the forecaster drives each car toward its own factor times the limit;

and, on request (:meth:`PredictionStack.forecast`), the forecast hypotheses of every car
with that context. :meth:`PredictionStack.frames` runs the stack over a whole trajectory
table, frame by frame and causally, which is how the command line and the scripts use it.

Births. A new track has an estimate once the tracker has ``init_samples`` measurements of
it; the tracker then also gives the filtered estimates of the buffered samples
(``Tracker.backfill``). They are fed to CHAMP and to the route context before the current
sample, in time order, at the frame of the birth: they use only measurements up to that
frame, so this is causal, and it gives CHAMP the same sample sequence as an offline run
over the table. A car whose track ends (no measurement for ``max_missed`` s) is forgotten
by every stage; if it comes back it is a new track.

Without a tracker (``filtered=False``) the frames carry states directly
(:meth:`PredictionStack.observe`): clean ground truth, or estimates made elsewhere.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from predictor._jit import njit
from predictor.champ import BatchChamp, ChampParams, Segment
from predictor.exit_intent import junction_arm
from predictor.forecast import CarContext, Forecaster, ForecastParams, Hypothesis, Model
from predictor.indicators import RIGHT, IndicatorModel, exit_likelihood_ratio
from predictor.lanematch import LaneMatcher
from predictor.policies import ESTIMATE_RESIDUALS, POLICY_NAMES, PolicyLibrary, PolicyParams
from predictor.roadmap import Lane, RoadMap
from predictor.speed_factor import SpeedFactorModel, update_factors
from predictor.tracker import Estimates, FilterParams, Tracker
from predictor.tracks import Tracks

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_KINDS: tuple[str, ...] = (
    "approach", "entry_connection", "ring", "ring_connection", "exit_connection", "exit",
    "other",
)  # fmt: skip
_APPROACH = _KINDS.index("approach")
_ENTRY_CONNECTION = _KINDS.index("entry_connection")
_RING = _KINDS.index("ring")
_RING_CONNECTION = _KINDS.index("ring_connection")
_EXIT_CONNECTION = _KINDS.index("exit_connection")
_EXIT = _KINDS.index("exit")
_MERGE = POLICY_NAMES.index("merge")


class StackError(ValueError):
    """A frame or a request the stack cannot take (bad shapes, no map, wrong mode)."""


@dataclass(frozen=True)
class Birth:
    """A track that started in a frame: the samples it was initialised from.

    Attributes:
        times: (K,) s; the last is the frame's.
        x: (K, 5) the tracker's estimates of those samples (filtered after the fit).
        P: (K, 5, 5) their covariances.
        policy: (K - 1,) CHAMP's current policy (index into ``POLICY_NAMES``) after each
            sample but the last (the frame's own answer is in the frame).
        posterior: (K - 1,) its probability.
    """

    times: FloatArray
    x: FloatArray
    P: FloatArray
    policy: IntArray
    posterior: FloatArray


@dataclass(frozen=True)
class Frame:
    """What the stack knows of every tracked car after one sensor frame.

    Attributes:
        time: s.
        ids: Track ids with an estimate now, (N,).
        x: (N, 5) states ``[x m, y m, theta rad, v m/s, omega rad/s]``.
        P: (N, 5, 5) covariances.
        measured: (N,) whether the car had a measurement in this frame.
        mode_probabilities: (N, modes) the tracker's mode probabilities.
        policy: (N,) index into ``POLICY_NAMES`` of CHAMP's current policy.
        posterior: (N,) CHAMP's posterior probability of that policy.
        merge_probability: (N,) P(the car is merging now).
        lane: (N,) index into ``RoadMap.lanes`` (insertion order) of the matched lane.
        along: (N,) arc position on that lane, m.
        entry_arm: (N,) arm the car came from, -1 while unknown.
        exits_passed: (N,) exits the car has passed on the ring.
        births: The tracks that started in this frame, by id.
        ended: The tracks that ended in this frame (stale, or ended by the caller since
            the last frame), by id, with CHAMP's MAP segmentation of their samples (empty
            without CHAMP).
        exit_signal: (N,) the turn indicator's likelihood ratio of "leaves at the next
            exit" over "stays" (:func:`~predictor.indicators.exit_likelihood_ratio` of the
            right-indicator detections in the car's last ``IndicatorModel.window`` s of
            measured frames on the ring); NaN off the ring or before its first
            indicator reading; None when no indicators are given at all.
        length: (N,) each car's length as last given to :meth:`PredictionStack.step`, m
            (NaN unknown); None when no lengths are given at all.
        speed_factor: (N,) each driver's speed factor, the posterior mean of
            :mod:`predictor.speed_factor` (the prior mean before any evidence); None
            without a map or with ``speed_factor_model=None``.
    """

    time: float
    ids: tuple[str, ...]
    x: FloatArray
    P: FloatArray
    measured: NDArray[np.bool_]
    mode_probabilities: FloatArray
    policy: IntArray
    posterior: FloatArray
    merge_probability: FloatArray
    lane: IntArray
    along: FloatArray
    entry_arm: IntArray
    exits_passed: IntArray
    births: Mapping[str, Birth] = field(default_factory=dict)
    ended: Mapping[str, list[Segment]] = field(default_factory=dict)
    exit_signal: FloatArray | None = None
    length: FloatArray | None = None
    speed_factor: FloatArray | None = None

    @property
    def policies(self) -> list[str]:
        """CHAMP's current policy of each car, by name."""
        return [POLICY_NAMES[i] for i in self.policy]

    def contexts(self, cars: IntArray | None = None) -> list[CarContext]:
        """The forecaster's context of each car (or of ``cars``, indices into the frame).

        Entry arm, exits passed and merge posterior; the merge posterior is None where the
        stack does not segment (NaN in the frame).
        """
        idx = slice(None) if cars is None else cars
        n = len(self.entry_arm[idx])
        signal = [math.nan] * n if self.exit_signal is None else self.exit_signal[idx].tolist()
        length = [math.nan] * n if self.length is None else self.length[idx].tolist()
        factor = [math.nan] * n if self.speed_factor is None else self.speed_factor[idx].tolist()
        return [
            CarContext(None if e < 0 else e, p, None if m != m else m, None if q != q else q,
                       length=None if g != g else g, speed_factor=None if f != f else f)
            for e, p, m, q, g, f in zip(self.entry_arm[idx].tolist(),
                                        self.exits_passed[idx].tolist(),
                                        self.merge_probability[idx].tolist(), signal, length,
                                        factor, strict=True)
        ]  # fmt: skip


class _Context:
    """Route context of every car, by slot (arrays grow by doubling).

    Per slot: the entry arm (-1 unknown); the ring junction the car is at or passed last
    (its own entry junction before it reaches another; -1 none), whether that is its entry
    junction, the exits counted before it, and whether that junction's exit counts as
    passed (the car stayed on the ring there).
    """

    _FIELDS = (("entry", -1), ("junction", -1), ("at_entry", 0), ("before", 0), ("stayed", 0))

    def __init__(
        self,
        capacity: int = 16,
        window: int = 10,
        log_prior: FloatArray | None = None,
        prior_mean: float = math.nan,
    ) -> None:
        self.slot: dict[str, int] = {}
        self.window = window
        # each driver's log posterior of its speed factor on the model's grid, and its mean
        self.log_prior = np.zeros(1) if log_prior is None else log_prior
        self.prior_mean = prior_mean
        self.factor = np.repeat(self.log_prior[None], capacity, axis=0)
        self.factor_mean = np.full(capacity, prior_mean)
        # the right-indicator detections of each car's last ``window`` measured frames
        # on the ring (a ring buffer per slot), how many it holds and where the next goes
        self.signal = np.zeros((capacity, window), dtype=np.bool_)
        self.signal_count = np.zeros(capacity, dtype=np.intp)
        self.signal_next = np.zeros(capacity, dtype=np.intp)
        self.length = np.full(capacity, np.nan)  # each car's last given length, m
        self.entry = np.full(capacity, -1, dtype=np.intp)
        self.junction = np.full(capacity, -1, dtype=np.intp)
        self.at_entry = np.zeros(capacity, dtype=bool)
        self.before = np.zeros(capacity, dtype=np.intp)
        self.stayed = np.zeros(capacity, dtype=np.intp)
        self.free = list(range(capacity - 1, -1, -1))

    def slots(self, ids: Sequence[str]) -> IntArray:
        """Slots of ``ids``, new ones allocated (nothing known, nothing passed)."""
        out = np.empty(len(ids), dtype=np.intp)
        for i, car in enumerate(ids):
            s = self.slot.get(car)
            if s is None:
                if not self.free:
                    cap = len(self.entry)
                    for name, fill in self._FIELDS:
                        old = getattr(self, name)
                        setattr(self, name, np.concatenate([old, np.full(cap, fill, old.dtype)]))
                    self.signal = np.concatenate([self.signal, np.zeros_like(self.signal)])
                    self.signal_count = np.concatenate([self.signal_count, np.zeros(cap, np.intp)])
                    self.signal_next = np.concatenate([self.signal_next, np.zeros(cap, np.intp)])
                    self.length = np.concatenate([self.length, np.full(cap, np.nan)])
                    self.factor = np.concatenate([self.factor, self.factor])
                    self.factor_mean = np.concatenate([self.factor_mean, self.factor_mean])
                    self.free = list(range(2 * cap - 1, cap - 1, -1))
                s = self.slot[car] = self.free.pop()
                for name, fill in self._FIELDS:
                    getattr(self, name)[s] = fill
                self.signal[s] = False
                self.signal_count[s] = self.signal_next[s] = 0
                self.length[s] = np.nan
                self.factor[s] = self.log_prior
                self.factor_mean[s] = self.prior_mean
            out[i] = s
        return out

    def drop(self, car: str) -> None:
        s = self.slot.pop(car, None)
        if s is not None:
            self.free.append(s)

    def indicators(
        self, slots: IntArray, codes: NDArray[np.int8], on_ring: NDArray[np.bool_]
    ) -> None:
        """Take one frame's indicator readings ``codes`` (-1: not measured) of ``slots``.

        Off the ring a car's buffer empties (its signal there says nothing about the ring's
        exits); on the ring a measured frame adds whether it showed the right indicator.
        """
        off = slots[~on_ring]
        self.signal[off] = False
        self.signal_count[off] = 0
        self.signal_next[off] = 0
        take = on_ring & (codes >= 0)
        s = slots[take]
        self.signal[s, self.signal_next[s]] = codes[take] == RIGHT
        self.signal_next[s] = (self.signal_next[s] + 1) % self.window
        self.signal_count[s] = np.minimum(self.signal_count[s] + 1, self.window)

    def detections(self, slots: IntArray) -> tuple[IntArray, IntArray]:
        """Right-indicator detections and frames held, per slot."""
        return self.signal[slots].sum(axis=1).astype(np.intp), self.signal_count[slots]


class PredictionStack:
    """Tracker, online CHAMP, route context and forecaster over sensor frames.

    Args:
        road: The roundabout. None: tracking only (plain filter, no CHAMP, no forecasts).
        dt: Time between frames, s.
        filter_params: Tracker settings (default: the map-aided IMM).
        policy_params: Residual model and controller of CHAMP's policies (default:
            :data:`~predictor.policies.ESTIMATE_RESIDUALS`, for tracker estimates).
        champ_params: CHAMP's segment-length prior and pruning.
        forecast_params: Forecaster settings.
        forecast_model: ``"policy"`` (route hypotheses), ``"ctrv"`` or ``"cv"``.
        filtered: False: no tracker; frames carry states (:meth:`observe`).
        segment: False: no CHAMP (tracking and context only; forecasts without the
            merge evidence).
        map_aid: False: the tracker runs without the map (the plain filter), while CHAMP,
            the context and the forecasts still use it; for a map that is only roughly
            where the lanes are.
        indicator_model: How the turn indicators given to :meth:`step` were sensed
            (driver compliance, detection errors, the window of frames counted), for
            their likelihood ratio (default :class:`~predictor.indicators.IndicatorModel`).
        speed_factor_model: Prior and likelihood of each driver's speed factor, estimated
            from its speeds on lanes with a known limit and given to the forecaster
            (:mod:`predictor.speed_factor`); None: not estimated (every driver has
            ``ForecastParams.speed_factor``).
    """

    def __init__(
        self,
        road: RoadMap | None,
        dt: float,
        *,
        filter_params: FilterParams | None = None,
        policy_params: PolicyParams | None = None,
        champ_params: ChampParams | None = None,
        forecast_params: ForecastParams | None = None,
        forecast_model: Model = "policy",
        filtered: bool = True,
        segment: bool = True,
        map_aid: bool = True,
        indicator_model: IndicatorModel | None = None,
        speed_factor_model: SpeedFactorModel | None = SpeedFactorModel(),  # noqa: B008
    ) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise StackError(f"dt must be a positive number of seconds, got {dt!r}")
        self.road = road
        self.dt = float(dt)
        self.indicator_model = indicator_model or IndicatorModel()
        self._window = max(1, round(self.indicator_model.window / self.dt))
        self._indicators = False  # whether any frame brought indicators
        self._lengths = False  # whether any frame brought lengths
        self._aid = road if map_aid else None
        self.tracker = Tracker(dt, filter_params, self._aid) if filtered else None
        self.champ: BatchChamp | None = None
        self.forecaster: Forecaster | None = None
        self._matcher: LaneMatcher | None = None
        if road is not None:
            self._matcher = LaneMatcher(road)
            self.forecaster = Forecaster(road, forecast_params, forecast_model)
            if segment:
                library = PolicyLibrary(road, policy_params or ESTIMATE_RESIDUALS)
                self.champ = BatchChamp(library, dt, champ_params)
            lanes = list(road.lanes.values())
            self._lane_kind = np.array([_KINDS.index(ln.kind) for ln in lanes], dtype=np.intp)
            self._lane_arm = np.array(
                [-1 if ln.arm is None else ln.arm for ln in lanes], dtype=np.intp
            )
            self._lane_junction = np.array([_junction(road, ln) for ln in lanes], dtype=np.intp)
        self._filter_params = filter_params
        self.speed_factor_model = speed_factor_model if road is not None else None
        self._factor_grid = np.zeros(1)
        self._log_prior: FloatArray | None = None
        self._prior_mean = math.nan
        self._frame_count = 0  # frames taken since the last reset (the updates' turns)
        self._every = 1
        if self.speed_factor_model is not None and road is not None:
            model = self.speed_factor_model
            self._factor_grid = model.grid()
            self._log_prior = model.log_prior()
            self._prior_mean = model.grid_prior_mean()
            self._every = max(1, round(model.update_period / self.dt))
            # the limit that counts on each lane (NaN: unknown, or a junction lane)
            self._factor_limit = np.array(
                [ln.speed if ln.speed and ln.kind in ("approach", "ring", "exit") else np.nan
                 for ln in lanes], dtype=np.float64,
            )  # fmt: skip
        self._ctx = _Context(window=self._window, log_prior=self._log_prior,
                             prior_mean=self._prior_mean)  # fmt: skip
        self._ids: tuple[str, ...] = ()
        self._frame: Frame | None = None
        self._ended: dict[str, list[Segment]] = {}

    def reset(self) -> None:
        """Forget every car (a new episode or recording); keep the map's prepared tables.

        The forecaster's route cache, CHAMP's policy library and the lane matcher depend
        only on the map, so they are kept: a reset costs a new tracker and CHAMP state.
        """
        if self.tracker is not None:
            self.tracker = Tracker(self.dt, self._filter_params, self._aid)
        if self.champ is not None:
            self.champ = BatchChamp(self.champ.library, self.dt, self.champ.params)
        self._ctx = _Context(window=self._window, log_prior=self._log_prior,
                             prior_mean=self._prior_mean)  # fmt: skip
        self._frame_count = 0
        self._indicators = False
        self._lengths = False
        self._ids = ()
        self._frame = None
        self._ended = {}

    # ------------------------------------------------------------------ frames
    @property
    def frame(self) -> Frame | None:
        """The last frame's output (None before the first)."""
        return self._frame

    @property
    def track_ids(self) -> tuple[str, ...]:
        """Ids of the cars with an estimate now."""
        return self._ids

    def step(
        self,
        time: float,
        ids: Sequence[str],
        z: FloatArray,
        indicators: NDArray[np.integer] | None = None,
        lengths: FloatArray | None = None,
    ) -> Frame:
        """Take one sensor frame: measurements ``z: (M, 3)`` ``[x m, y m, theta rad]`` of ``ids``.

        Every tracked car is predicted to ``time``, the measured ones updated, new ids
        start tracks and stale tracks end (see :class:`~predictor.tracker.Tracker`); then
        CHAMP and the context take every car's new estimate. ``indicators`` (M,) are the
        sensed turn indicators of ``ids`` (codes of :mod:`predictor.indicators`), if any:
        they give the frame's ``exit_signal``. ``lengths`` (M,) are the cars' lengths, m,
        if known (NaN: unknown): the forecasts' gaps are between bumpers.

        Raises:
            StackError: the stack has no tracker (``filtered=False``).
            ValueError: as :meth:`Tracker.step` (time not advancing by ``dt``, repeated
                ids, non-finite measurements).
        """
        if self.tracker is None:
            raise StackError("this stack has no tracker (filtered=False): use observe()")
        codes = None
        if indicators is not None:
            codes = np.asarray(indicators).reshape(-1)
            if len(codes) != len(ids):
                raise StackError(f"{len(ids)} ids but {len(codes)} indicator readings")
            if codes.size and (int(codes.min()) < 0 or int(codes.max()) > 2):
                raise StackError("indicator codes must be 0 (none), 1 (right) or 2 (left)")
        sizes = _length_map(ids, lengths)
        est = self.tracker.step(time, ids, z)
        births: dict[str, Birth] = {}
        if self.tracker.backfill:
            births = self._replay_births(self.tracker.backfill)
            self.tracker.backfill = {}
        signals = None if codes is None else dict(zip(ids, codes.tolist(), strict=True))
        return self._advance(est, births, signals, sizes)

    def observe(
        self,
        time: float,
        ids: Sequence[str],
        x: FloatArray,
        P: FloatArray | None = None,
        lengths: FloatArray | None = None,
    ) -> Frame:
        """Take one frame of states ``x: (M, 5)`` directly (a stack with ``filtered=False``).

        Cars not listed are ended. ``P`` (M, 5, 5) defaults to a small diagonal (clean data).
        ``lengths`` as in :meth:`step`.
        """
        if self.tracker is not None:
            raise StackError("this stack filters measurements: use step()")
        x = np.asarray(x, dtype=np.float64).reshape(-1, 5)
        if len(x) != len(ids):
            raise StackError(f"{len(ids)} ids but {len(x)} states")
        if P is None:
            P = np.repeat(_CLEAN_COV[None], len(x), axis=0)
        est = Estimates(float(time), tuple(ids), x, np.asarray(P, dtype=np.float64),
                        np.ones(len(x), dtype=bool), np.ones((len(x), 1)))  # fmt: skip
        return self._advance(est, {}, None, _length_map(ids, lengths))

    def _replay_births(
        self, backfill: dict[str, tuple[FloatArray, FloatArray, FloatArray]]
    ) -> dict[str, Birth]:
        """Feed the new tracks' buffered estimates (all but the current) to CHAMP and context."""
        born = list(backfill)
        hist = [backfill[car][1][:-1] for car in born]
        k = max(len(h) for h in hist)
        pol = np.zeros((len(born), k), dtype=np.intp)
        post = np.ones((len(born), k))
        if self.road is not None:
            for j in range(k):
                sel = [i for i, h in enumerate(hist) if j < len(h)]
                x = np.array([hist[i][j] for i in sel])
                got = self._champ_and_context([born[i] for i in sel], x)
                pol[sel, j], post[sel, j] = got[0], got[1]
        return {
            car: Birth(*backfill[car], pol[i, : len(hist[i])], post[i, : len(hist[i])])
            for i, car in enumerate(born)
        }

    def _advance(
        self,
        est: Estimates,
        births: dict[str, Birth],
        indicators: dict[str, int] | None = None,
        lengths: dict[str, float] | None = None,
    ) -> Frame:
        ids = est.ids
        now = set(ids)
        for car in [c for c in self._ids if c not in now]:  # in order: slots reused alike
            self.end_track(car)
        self._ids = ids
        ended, self._ended = self._ended, {}
        n = len(ids)
        if self.road is None:
            zeros, minus = np.zeros(n, dtype=np.intp), np.full(n, -1, dtype=np.intp)
            policy, post, lane, along, entry, passed = zeros, np.ones(n), minus, np.zeros(n), \
                minus, zeros  # fmt: skip
        else:
            policy, post, lane, along, entry, passed = self._champ_and_context(list(ids), est.x)
        merge = np.where(policy == _MERGE, post, 1.0 - post)
        if self.champ is None:
            merge = np.full(n, np.nan)
        self._indicators = self._indicators or indicators is not None
        self._lengths = self._lengths or lengths is not None
        signal = length = factor = None
        model = self.speed_factor_model
        if (self._indicators or self._lengths or model) and self.road is not None:
            slots = self._ctx.slots(list(ids))  # allocated by the context above: a lookup
            if model is not None:
                # measured frames on lanes whose limit counts; the others change nothing
                limit = np.where(est.measured, self._factor_limit[lane], np.nan)
                std = np.sqrt(np.maximum(est.P[:, 3, 3], 0.0))
                update_factors(self._ctx.factor, self._ctx.factor_mean, slots, est.x[:, 3], std,
                               limit, self._factor_grid,
                               self._every * self.dt / model.correlation_time,
                               model.free_share, model.min_speed_std, model.min_ratio,
                               self._frame_count, self._every)  # fmt: skip
                self._frame_count += 1
                factor = self._ctx.factor_mean[slots]
            if self._indicators:
                codes = np.array([indicators.get(car, -1) if indicators else -1 for car in ids],
                                 dtype=np.int8)  # fmt: skip
                kind = self._lane_kind[lane]
                on_ring = (kind == _RING) | (kind == _RING_CONNECTION)
                self._ctx.indicators(slots, codes, on_ring)
                on, frames = self._ctx.detections(slots)
                signal = np.where(
                    on_ring & (frames > 0),
                    exit_likelihood_ratio(on, frames, self.indicator_model),
                    np.nan,
                )
            if self._lengths:
                sizes = np.array([lengths.get(car, math.nan) if lengths else math.nan
                                  for car in ids])  # fmt: skip
                known = np.isfinite(sizes)
                self._ctx.length[slots[known]] = sizes[known]
                length = self._ctx.length[slots]
        self._frame = Frame(
            est.time, ids, est.x, est.P, est.measured, est.mode_probabilities, policy, post,
            merge, lane, along, entry, passed, births, ended, signal, length, factor,
        )  # fmt: skip
        return self._frame

    def _champ_and_context(
        self, ids: list[str], x: FloatArray
    ) -> tuple[IntArray, FloatArray, IntArray, FloatArray, IntArray, IntArray]:
        """CHAMP update and route context of cars ``ids`` with states ``x`` (N, 5)."""
        assert self._matcher is not None and self.forecaster is not None
        n = len(ids)
        if n == 0:
            e = np.zeros(0, dtype=np.intp)
            return e, np.zeros(0), e, np.zeros(0), e, e
        lane, _, along = self._matcher.match(x[:, :2], x[:, 2], self.forecaster.params.max_angle)
        if self.champ is not None:
            champ_match = None
            if self.champ.library.params.max_angle == self.forecaster.params.max_angle:
                champ_match = (lane, along)
            policy, post = self.champ.update(ids, x[:, :2], x[:, 2], x[:, 3], champ_match)
        else:
            policy, post = np.zeros(n, dtype=np.intp), np.full(n, 0.5)
        ctx = self._ctx
        slots = ctx.slots(ids)
        entry = np.empty(n, dtype=np.intp)
        passed = np.empty(n, dtype=np.intp)
        _context_kernel(slots, lane, self._lane_kind, self._lane_arm, self._lane_junction,
                        ctx.entry, ctx.junction, ctx.at_entry, ctx.before, ctx.stayed,
                        entry, passed)  # fmt: skip
        return policy, post, lane, along, entry, passed

    def end_track(self, track_id: str) -> list[Segment]:
        """Forget ``track_id`` in every stage now (it left the sensor range for good).

        Returns CHAMP's MAP segmentation of its samples (empty without CHAMP or when the
        stack did not know the car); the next frame lists it in ``ended`` too.
        """
        if self.tracker is not None:
            self.tracker.end_track(track_id)
        segments: list[Segment] = []
        if self.champ is not None and track_id in self.champ.track_ids:
            segments = self.champ.segments(track_id)
            self.champ.drop([track_id])
        if track_id in self._ctx.slot:
            self._ctx.drop(track_id)
            self._ended[track_id] = segments
        if track_id in self._ids:
            self._ids = tuple(car for car in self._ids if car != track_id)
        return segments

    # ------------------------------------------------------------------ outputs
    def forecast(
        self,
        frame: Frame | None = None,
        cars: IntArray | None = None,
        traffic: tuple[FloatArray, Sequence[CarContext]] | None = None,
    ) -> list[list[Hypothesis]]:
        """Forecast hypotheses of the cars of ``frame`` (default: the last), most likely first.

        Every car of the frame is traffic to the others (with the interaction-aware
        forecaster, ``ForecastParams.interaction``), whether it is forecast or not.

        Args:
            frame: A frame of this stack (default: the last one).
            cars: Indices of the frame's cars to forecast (default: all), (K,).
            traffic: More cars that the forecast cars react to but that are not
                forecast: their states (M, 5) ``[x, y, theta, v, omega]`` and contexts,
                e.g. the ego with its own route (``CarContext(exit_arm=...)``).

        Returns:
            Per car (in the order of ``cars``), its hypotheses, most likely first.

        Raises:
            StackError: no map, no frame yet, or ``traffic`` states and contexts that
                do not match.
        """
        if self.forecaster is None:
            raise StackError("forecasts need a road map")
        frame = frame or self._frame
        if frame is None:
            raise StackError("no frame yet: call step() first")
        idx = np.arange(len(frame.ids)) if cars is None else np.asarray(cars, dtype=np.intp)
        if idx.size == 0:
            return []
        x, P, ctx = frame.x, frame.P, frame.contexts()
        lane, along = frame.lane, frame.along
        if traffic is not None:
            tx = np.asarray(traffic[0], dtype=np.float64).reshape(-1, 5)
            if len(tx) != len(traffic[1]):
                raise StackError(f"traffic: {len(tx)} states but {len(traffic[1])} contexts")
            if len(tx):
                assert self._matcher is not None
                t_lane, _, t_along = self._matcher.match(
                    tx[:, :2], tx[:, 2], self.forecaster.params.max_angle
                )
                x = np.concatenate([x, tx])
                P = np.concatenate([P, np.repeat(_CLEAN_COV[None], len(tx), axis=0)])
                ctx = [*ctx, *traffic[1]]
                lane, along = np.concatenate([lane, t_lane]), np.concatenate([along, t_along])
        return self.forecaster.forecast(x, P, ctx, match=(lane, along), targets=idx)

    def segments(self, track_id: str) -> list[Segment]:
        """CHAMP's MAP segmentation of ``track_id``'s samples so far (sample indices)."""
        if self.champ is None:
            raise StackError("this stack does not segment (segment=False or no map)")
        return self.champ.segments(track_id)

    # ------------------------------------------------------------------ tables
    def frames(
        self,
        tracks: Tracks,
        *,
        progress: Callable[[int, int], None] | None = None,
        every_row: bool = False,
    ) -> Iterator[TableStep]:
        """Run the stack over a trajectory table, one frame per time step, causally.

        Frames run from the table's first to its last time step, including steps with no
        rows (predict-only). Each track is ended right after its last row's frame, so a
        car's estimates never outlive its data, and its CHAMP segmentation comes back in
        that step's ``ended``. ``progress(done, total)`` is called after each frame.

        A row the tracker cannot estimate (a gap in the first ``init_samples`` rows of a
        track, or of its restart after it was dropped) just has no estimate; with
        ``every_row`` (for outputs that need one per row) that is an error, found before
        any work.

        Raises:
            StackError: the table's time step differs from the stack's ``dt``; with
                ``every_row``, a row would get no estimate.
        """
        n = len(tracks)
        if n == 0:
            return
        dt = tracks.time_step()
        if abs(dt - self.dt) > 1e-6 * max(1.0, self.dt):
            raise StackError(
                f"the table's time step is {dt:g} s but the stack's dt is {self.dt:g} s"
            )
        t0 = float(np.min(tracks.time))
        tick = np.rint((tracks.time - t0) / dt).astype(np.int64)
        order = np.argsort(tick, kind="stable")
        total = int(tick.max()) + 1
        starts = np.searchsorted(tick[order], np.arange(total + 1))
        ids_all = tracks.track_id.tolist()
        ticks_of: dict[str, tuple[NDArray[np.int64], IntArray]] = {}  # per track, in order
        ending: dict[int, list[str]] = {}
        for tid, idx in tracks.groups():
            ticks_of[tid] = (tick[idx], idx)
            ending.setdefault(int(tick[idx[-1]]), []).append(tid)
        if every_row and self.tracker is not None:
            params = self.tracker.params
            drop_after = math.floor(params.max_missed / dt + 1e-9) + 1
            for tid, (ticks, idx) in ticks_of.items():
                lost = _first_unestimated(ticks, params.init_samples, drop_after)
                if lost >= 0:
                    raise StackError(
                        f"track {str(tid)!r} has a gap within {params.init_samples} rows of "
                        f"its start (or of its restart after a gap of more than "
                        f"{params.max_missed:g} s): the tracker starts a track from "
                        f"{params.init_samples} consecutive rows {dt:g} s apart, so its row "
                        f"at t={float(tracks.time[idx[lost]]):g} s would get no estimate"
                    )
        states = _table_states(tracks) if self.tracker is None else None
        codes = _indicator_codes(tracks)
        lengths = None
        if tracks.extra and "length" in tracks.extra:
            try:
                lengths = np.asarray(tracks.extra["length"], dtype=np.float64)
            except ValueError as err:
                raise StackError(f"the table's length column is not numeric: {err}") from None
        sample_rows: dict[str, list[int]] = {}  # per car: the table row of each CHAMP sample
        for k in range(total):
            rows = order[starts[k] : starts[k + 1]]
            ids = [ids_all[i] for i in rows]
            time = t0 + k * dt
            if states is None:
                z = np.column_stack([tracks.x[rows], tracks.y[rows], tracks.heading[rows]])
                frame = self.step(time, ids, z, None if codes is None else codes[rows],
                                  None if lengths is None else lengths[rows])  # fmt: skip
            else:
                frame = self.observe(
                    time, ids, states[rows], lengths=None if lengths is None else lengths[rows]
                )
            row_of = dict(zip(ids, rows.tolist(), strict=True))
            car_rows = np.array([row_of.get(car, -1) for car in frame.ids], dtype=np.intp)
            birth_rows = {}
            for car, b in frame.births.items():
                ticks, idx = ticks_of[car]
                want = np.rint((b.times[:-1] - t0) / dt).astype(np.int64)
                at = np.minimum(np.searchsorted(ticks, want), len(ticks) - 1)
                birth_rows[car] = np.where(ticks[at] == want, idx[at], -1).astype(np.intp)
                sample_rows[car] = birth_rows[car].tolist()
            for car, row in zip(frame.ids, car_rows.tolist(), strict=True):
                sample_rows.setdefault(car, []).append(row)
            ended = dict(frame.ended)
            for tid in ending.get(k, ()):
                if tid in self._ctx.slot:
                    ended[tid] = self.end_track(tid)
                    del self._ended[tid]
            ended_rows = {car: np.array(sample_rows.pop(car, []), dtype=np.intp) for car in ended}
            yield TableStep(frame, rows, car_rows, birth_rows, ended, ended_rows)
            if progress is not None:
                progress(k + 1, total)


@dataclass(frozen=True)
class TableStep:
    """One frame of :meth:`PredictionStack.frames` with its place in the table.

    Attributes:
        frame: The stack's output.
        rows: (M,) table rows of this time step.
        car_rows: (N,) for each car of the frame, the table row of its sample now, or -1
            (predicted only).
        birth_rows: For each car born now, the rows of its replayed samples (K - 1,).
        ended: Cars ended at this step (stale, or after their last row), with CHAMP's
            MAP segmentation of their samples.
        ended_rows: For each ended car, the table row of each of its CHAMP samples (-1
            where a sample had no row: predicted only), so ``rows[seg.start : seg.end + 1]``
            are a segment's samples.
    """

    frame: Frame
    rows: IntArray
    car_rows: IntArray
    birth_rows: Mapping[str, IntArray]
    ended: Mapping[str, list[Segment]]
    ended_rows: Mapping[str, IntArray]


def _length_map(ids: Sequence[str], lengths: FloatArray | None) -> dict[str, float] | None:
    """``lengths`` (M,) of ``ids`` by id, checked (StackError if they do not fit)."""
    if lengths is None:
        return None
    out = np.asarray(lengths, dtype=np.float64).reshape(-1)
    if len(out) != len(ids):
        raise StackError(f"{len(ids)} ids but {len(out)} lengths")
    if np.any(out <= 0) or np.any(np.isinf(out)):
        raise StackError("a car's length must be a number > 0 m (NaN: unknown)")
    return dict(zip(ids, out.tolist(), strict=True))


def _indicator_codes(tracks: Tracks) -> NDArray[np.int8] | None:
    """The table's ``indicator`` column as codes (None without the column)."""
    from predictor.indicators import indicator_codes

    col = getattr(tracks, "indicator", None)
    if col is None:
        return None
    arr = np.asarray(col)
    if arr.dtype.kind in "iu":
        return arr.astype(np.int8)
    return indicator_codes(arr)


def _junction(road: RoadMap, lane: Lane) -> int:
    """The ring junction a lane belongs to, by its arm (-1 for lanes of no junction).

    Approach and entry lanes belong to their arm's junction; a ring junction lane to the
    arm whose exit branches off at its junction node (-1 at a ring node without an exit:
    an entry-only arm's, or a node of no arm, which the context does not count).
    """
    if lane.kind in ("approach", "entry_connection"):
        return -1 if lane.arm is None else lane.arm
    if lane.kind != "ring_connection":
        return -1
    arm, _ = junction_arm(road, lane.id)
    return -1 if arm is None else arm


@njit
def _context_kernel(
    slots: IntArray,
    lane: IntArray,
    lane_kind: IntArray,
    lane_arm: IntArray,
    lane_junction: IntArray,
    entry: IntArray,
    junction: IntArray,
    at_entry: NDArray[np.bool_],
    before: IntArray,
    stayed: IntArray,
    out_entry: IntArray,
    out_passed: IntArray,
) -> None:
    """Advance every car's route context by one sample on its matched lane (see module doc).

    ``slots`` (N,) index the context arrays (updated in place); ``lane`` (N,) is each
    car's matched lane; ``out_entry`` and ``out_passed`` (N,) get its entry arm and exits
    passed.
    """
    for i in range(len(slots)):
        s, ln = slots[i], lane[i]
        kind, arm, jn = lane_kind[ln], lane_arm[ln], lane_junction[ln]
        if entry[s] < 0 and kind == _APPROACH:
            entry[s] = arm
        # before its first ring junction, a car on an approach or entry lane is at its entry
        if (junction[s] < 0 or at_entry[s]) and (kind == _APPROACH or kind == _ENTRY_CONNECTION):
            junction[s] = jn
            at_entry[s] = True
        # at another ring junction with an exit: the last one's exit was passed (unless it
        # was the entry); ring junctions without an exit (jn < 0) change nothing
        if kind == _RING_CONNECTION and jn >= 0 and jn != junction[s]:
            if junction[s] >= 0 and not at_entry[s]:
                before[s] += 1
            junction[s] = jn
            at_entry[s] = False
        if not at_entry[s] and junction[s] >= 0:
            # on that junction's ring lane, or the ring after it: it stays; its exit: it left
            if kind == _RING_CONNECTION or kind == _RING:
                stayed[s] = 1
            elif (kind == _EXIT_CONNECTION or kind == _EXIT) and arm == junction[s]:
                stayed[s] = 0
        out_entry[i] = entry[s]
        out_passed[i] = before[s] + stayed[s]


#: Covariance given to clean states (``observe`` without P), in the state's units squared.
_CLEAN_COV = np.diag([0.01, 0.01, 1e-4, 0.01, 1e-4])


#: Window of the yaw rate derived from clean tracks without a ``yaw_rate`` column, s.
YAW_RATE_WINDOW = 0.1


def _table_states(tracks: Tracks) -> FloatArray:
    """States ``(N, 5)`` of a table of clean tracks or estimates.

    Speed from the ``speed`` column or, without one, from position differences (the
    first row of a track takes its second's). Yaw rate from ``yaw_rate`` or, without one
    (recorded datasets have none), the backward difference of the unwrapped heading over
    the last :data:`YAW_RATE_WINDOW` s worth of rows (fewer at a track's start, 0 on its
    first row; across a gap the same number of rows, divided by the time they span).
    Both use only rows up to their own, so forecasts from them stay causal. The
    window is short because recorded headings come smoothed: on INTERACTION's FT and OF
    (vehicle_tracks_000, 10 Hz) the one-step yaw rate changes from step to step by
    0.007 / 0.011 rad/s (std / sqrt 2), a three-step one by 0.006 / 0.010, while three
    steps lag the rate by 0.15 s, 0.05 rad/s at a typical 0.3 rad/s^2 of yaw
    acceleration at a ring entry (0 to 0.4 rad/s in about 1.5 s); 0.1 s is one row at
    10 Hz, two at 25 Hz.
    """
    speed = tracks.speed
    if speed is None:
        speed = np.zeros(len(tracks))
        for _, idx in tracks.groups():
            if len(idx) > 1:
                step = np.hypot(np.diff(tracks.x[idx]), np.diff(tracks.y[idx])) / np.diff(
                    tracks.time[idx]
                )
                speed[idx] = np.concatenate([[step[0]], step])
    yaw = tracks.yaw_rate
    if yaw is None:
        yaw = np.zeros(len(tracks))
        multi = any(len(idx) > 1 for _, idx in tracks.groups())
        w = max(1, round(YAW_RATE_WINDOW / tracks.time_step())) if multi else 1
        for _, idx in tracks.groups():
            h, t = np.unwrap(tracks.heading[idx]), tracks.time[idx]
            k = np.arange(len(idx))
            back = k - np.minimum(k, w)
            span = t - t[back]
            yaw[idx] = np.divide(h - h[back], span, out=np.zeros(len(idx)), where=span > 0)
    return np.column_stack([tracks.x, tracks.y, tracks.heading, speed, yaw])


def _first_unestimated(ticks: NDArray[np.int64], init: int, drop_after: int) -> int:
    """Position of a track's first row the tracker gives no estimate, or -1 if none.

    ``ticks`` are the track's row times in steps. The tracker buffers a new track until
    ``init`` consecutive rows have come (a gap starts the buffer again; those rows are
    estimated by the replay), then predicts through gaps; a gap of ``drop_after`` or more
    unmeasured steps drops the track, and its next rows start a new buffer.
    """
    run_start, active = 0, False
    for pos in range(1, len(ticks) + 1):
        if pos < len(ticks) and ticks[pos] == ticks[pos - 1] + 1:
            continue
        # rows run_start .. pos - 1 are one run of consecutive steps
        if not active and pos - run_start < init:
            return run_start
        active = True
        if pos < len(ticks) and ticks[pos] - ticks[pos - 1] - 1 >= drop_after:
            active = False  # dropped during the gap
        run_start = pos
    return -1
