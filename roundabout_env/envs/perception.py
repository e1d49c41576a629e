"""What the ego knows of the other cars: one :class:`Perception` per observation mode.

Each turns SUMO's states into a :class:`~roundabout_env.scene.Scene` (world frame):
``feed`` is called with every SUMO step (the tracker needs them all), ``sense`` once per
decision. ``truth``: SUMO's states; ``measured``: noisy positions and headings, speed
from the last two measurements; ``predicted``: the prediction stack on noisy measurements.

Turn indicators (``Scene.indicator``): ``truth`` sees SUMO's as they are. ``measured`` and
``predicted`` sense them with the config's :class:`~predictor.indicators.IndicatorModel`
(``indicator_compliance``, ``indicator_miss``, ``indicator_false``): whether a driver
signals at all is drawn once per driver id and episode, then every sensor frame (each
decision in ``measured``, each SUMO step in ``predicted``, where the codes go to the
stack with the positions) misses a lit indicator or sees a dark one lit
(:func:`predictor.indicators.sense`). These draws come from a generator spawned from the
episode's ``rng``, so the position noise is the same stream as without indicators.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from predictor.forecast import CarContext, Forecaster, ForecastParams
from predictor.indicators import sense
from predictor.roadmap import RoadMap
from predictor.stack import PredictionStack
from roundabout_env.config import RoundaboutConfig
from roundabout_env.envs.traffic import EGO
from roundabout_env.scene import Hypothesis, Scene
from roundabout_env.sumo_adapter import VehicleStates

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Percept:
    """A scene and the (N, 2, 2) covariance of its positions, m^2 (for the 95% ellipses)."""

    scene: Scene
    xy_cov: FloatArray


class Perception:
    """Base: ground truth of the cars within ``sensor_range`` of the ego (``truth``)."""

    def __init__(self, cfg: RoundaboutConfig, road: RoadMap) -> None:
        self.cfg = cfg
        self.road = road
        #: The ego's (entry arm, exit arm), set by the environment at each reset: in
        #: ``predicted`` mode the forecasts treat the ego, on that route, as traffic.
        self.ego_route: tuple[int, ...] | None = None
        self._intent: Forecaster | None = None  # for the neighbour intent without a stack
        self.indicator_model = cfg.indicator_model
        self.reset_noise(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator, states: VehicleStates) -> None:
        """Forget the last episode; measurement noise is drawn from ``rng`` from now on."""
        self.reset_noise(rng)

    def reset_noise(self, rng: np.random.Generator) -> None:
        """Draw noise from ``rng`` (indicators from a child of it) and forget the drivers."""
        self.rng = rng
        self._indicator_rng = _child(rng)
        self._complies: dict[str, bool] = {}

    def sense_indicators(self, ids: Sequence[str], true: NDArray[np.int8]) -> NDArray[np.int8]:
        """One sensor frame of the indicators ``true`` (codes) of the cars ``ids``.

        A driver seen for the first time this episode complies (signals at all) with
        probability ``indicator_compliance``, kept for the rest of the episode.
        """
        model, rng = self.indicator_model, self._indicator_rng
        new = [car for car in ids if car not in self._complies]
        if new:
            draws = rng.random(len(new)) < model.compliance
            self._complies.update(zip(new, draws.tolist(), strict=True))
        complies = np.array([self._complies[car] for car in ids], dtype=bool)
        return sense(np.asarray(true, dtype=np.int8), complies, model, rng)

    def feed(self, states: VehicleStates) -> None:
        """Take one SUMO step's states (only the tracker uses them)."""

    def sense(self, states: VehicleStates) -> Percept:
        """The scene at a decision step."""
        idx = self._in_range(states)
        s = states
        x, y, h, v = (s.xy[idx, 0].copy(), s.xy[idx, 1].copy(), s.heading[idx].copy(),
                      s.speed[idx].copy())  # fmt: skip
        ids = tuple(s.ids[i] for i in idx)
        merge = np.array([
            float(self.road.lanes[s.lane[i]].policy == "merge") if s.lane[i] in self.road.lanes
            else 0.0
            for i in idx
        ])  # fmt: skip
        percept = self._constant_velocity(ids, x, y, h, v, np.zeros(len(idx)), merge,
                                          s.indicator[idx])  # fmt: skip
        return self.with_intent(percept, states)

    def ego_traffic(self, states: VehicleStates) -> tuple[FloatArray, list[CarContext]] | None:
        """The ego as traffic for the forecasts: its own state (it knows it) and route.

        The cars ahead of the ego on its route are not slowed by it, but a car behind it
        follows it and a car at its yield line waits for it on the ring, as they do in
        SUMO. None before the environment has set :attr:`ego_route`.
        """
        if self.ego_route is None or EGO not in states.ids:
            return None
        e = states.index(EGO)
        x = np.array([[states.xy[e, 0], states.xy[e, 1], states.heading[e], states.speed[e], 0.0]])
        entry, exit_arm = self.ego_route[0], self.ego_route[-1]
        return x, [CarContext(entry_arm=entry, exit_arm=exit_arm, length=float(states.length[e]))]

    def with_intent(
        self,
        percept: Percept,
        states: VehicleStates,
        contexts: list[CarContext] | None = None,
        match: tuple[NDArray[np.intp], FloatArray] | None = None,
        forecaster: Forecaster | None = None,
    ) -> Percept:
        """``percept`` with each car's ``leave_probability`` (with ``neighbour_intent``).

        From the cars' route hypotheses (:meth:`Forecaster.reach_probability`) and the
        ring lane of the ego's merge: in ``predicted`` mode the stack's (entry arm, exits
        passed, indicator), in ``truth`` and ``measured`` each car's lane and the
        geometric prior only. 1 for every car once the ego is past its entry.
        """
        if not self.cfg.neighbour_intent:
            return percept
        scene = percept.scene
        n = len(scene.ids)
        ego = self.ego_traffic(states)
        if ego is None or n == 0:
            return percept
        if forecaster is None:
            if self._intent is None:
                self._intent = Forecaster(self.road, ForecastParams(horizon=self.cfg.horizon))
            forecaster = self._intent
        lane = forecaster.merge_lane(ego[0][0], ego[1][0])
        if lane is None:
            leave = np.ones(n)
        else:
            x = np.column_stack([scene.xy, scene.heading, scene.speed, np.zeros(n)])
            leave = 1.0 - forecaster.reach_probability(x, lane, contexts, match=match)
        return Percept(dataclasses.replace(scene, leave_probability=leave), percept.xy_cov)

    def _in_range(self, s: VehicleStates) -> list[int]:
        e = s.index(EGO)
        ex, ey = s.xy[e, 0], s.xy[e, 1]
        r = self.cfg.sensor_range
        return [
            i
            for i, vid in enumerate(s.ids)
            if vid != EGO and np.hypot(s.xy[i, 0] - ex, s.xy[i, 1] - ey) <= r
        ]

    def _constant_velocity(
        self,
        ids: tuple[str, ...],
        x: FloatArray,
        y: FloatArray,
        h: FloatArray,
        v: FloatArray,
        std: FloatArray,
        merge: FloatArray,
        indicator: NDArray[np.int8],
    ) -> Percept:
        dt = 0.1
        times = dt * np.arange(1, round(self.cfg.horizon / dt) + 1)
        cv = np.stack(
            [x[:, None] + (v * np.cos(h))[:, None] * times,
             y[:, None] + (v * np.sin(h))[:, None] * times], axis=-1,
        )  # fmt: skip
        hyps = tuple((("constant velocity", 1.0, cv[j]),) for j in range(len(ids)))
        scene = _scene(ids, x, y, h, v, std, std, merge, times, hyps, indicator)
        cov = np.zeros((len(ids), 2, 2))
        cov[:, 0, 0] = cov[:, 1, 1] = std**2
        return Percept(scene, cov)


class MeasuredPerception(Perception):
    """Noisy measurements at each decision; speed from the last two; merge 0.5 (unknown)."""

    def reset(self, rng: np.random.Generator, states: VehicleStates) -> None:
        """Forget the last measurements (a car's first has speed 0)."""
        super().reset(rng, states)
        self._last: dict[str, tuple[float, float]] = {}

    def sense(self, states: VehicleStates) -> Percept:
        """Measure the cars in range; std ``xy_std``, constant-velocity forecasts."""
        cfg, s = self.cfg, states
        idx = self._in_range(s)
        ids = tuple(s.ids[i] for i in idx)
        noise = self.rng.standard_normal((len(idx), 3)) * np.array(
            [cfg.xy_std, cfg.xy_std, cfg.heading_std]
        )
        x, y = s.xy[idx, 0] + noise[:, 0], s.xy[idx, 1] + noise[:, 1]
        h = s.heading[idx] + noise[:, 2]
        v = np.zeros(len(idx))
        for j, car in enumerate(ids):
            prev = self._last.get(car)
            if prev:
                v[j] = math.hypot(x[j] - prev[0], y[j] - prev[1]) / cfg.decision_period
        self._last = {car: (x[j], y[j]) for j, car in enumerate(ids)}
        std = np.full(len(idx), cfg.xy_std)
        seen = self.sense_indicators(ids, s.indicator[idx])
        percept = self._constant_velocity(ids, x, y, h, v, std, np.full(len(idx), 0.5), seen)
        return self.with_intent(percept, s)


class PredictedPerception(Perception):
    """The :class:`~predictor.stack.PredictionStack` fed noisy measurements every SUMO step."""

    def __init__(self, cfg: RoundaboutConfig, road: RoadMap) -> None:
        super().__init__(cfg, road)
        # built once: its map tables and route cache are kept between episodes
        # the stack weighs the indicators by the model they are sensed with
        self.stack = PredictionStack(
            road, cfg.step_length, forecast_params=ForecastParams(horizon=cfg.horizon),
            indicator_model=self.indicator_model,
        )  # fmt: skip
        self._noise_std = np.array([cfg.xy_std, cfg.xy_std, cfg.heading_std])
        self._fresh = True
        self._seen: dict[str, int] = {}  # each car's indicator as sensed in the last frame

    def reset(self, rng: np.random.Generator, states: VehicleStates) -> None:
        """Reset the stack (after the first episode) and feed it the first states."""
        super().reset(rng, states)
        if not self._fresh:
            self.stack.reset()
        self._fresh = False
        self.feed(states)

    def feed(self, states: VehicleStates) -> None:
        """Measure the cars in range (noisy x, y, heading) and step the stack."""
        e = states.index(EGO)
        d = states.xy - states.xy[e]
        in_range = np.hypot(d[:, 0], d[:, 1]) <= self.cfg.sensor_range
        in_range[e] = False
        near = np.flatnonzero(in_range)
        noise = self.rng.standard_normal((len(near), 3)) * self._noise_std
        z = np.column_stack([states.xy[near], states.heading[near]]) + noise
        ids = [states.ids[i] for i in near]
        seen = self.sense_indicators(ids, states.indicator[near])
        self._seen = dict(zip(ids, seen.tolist(), strict=True))
        # a camera sees each car's size as well as its position: its length, for the gaps
        self.stack.step(states.time, ids, z, indicators=seen, lengths=states.length[near])

    def sense(self, states: VehicleStates) -> Percept:
        """The stack's estimates, std, merge posterior and forecast hypotheses."""
        stack = self.stack
        est = stack.frame
        assert est is not None and stack.forecaster is not None
        hyps = stack.forecast(est, traffic=self.ego_traffic(states))
        fp = stack.forecaster.params
        hypotheses = tuple(
            tuple((hy.name, float(hy.probability), hy.mean) for hy in car) for car in hyps
        )
        seen = np.array([self._seen.get(car, 0) for car in est.ids], dtype=np.int8)
        scene = _scene(est.ids, est.x[:, 0], est.x[:, 1], est.x[:, 2], est.x[:, 3],
                       np.sqrt(est.P[:, 0, 0]), np.sqrt(est.P[:, 1, 1]), est.merge_probability,
                       fp.dt * np.arange(1, fp.steps + 1), hypotheses, seen)  # fmt: skip
        percept = Percept(scene, est.P[:, :2, :2].copy())
        if not self.cfg.neighbour_intent:
            return percept
        return self.with_intent(percept, states, est.contexts(), (est.lane, est.along),
                                stack.forecaster)  # fmt: skip


PERCEPTIONS: dict[str, type[Perception]] = {
    "truth": Perception,
    "measured": MeasuredPerception,
    "predicted": PredictedPerception,
}


def _scene(
    ids: Sequence[str],
    x: FloatArray,
    y: FloatArray,
    h: FloatArray,
    v: FloatArray,
    sx: FloatArray,
    sy: FloatArray,
    merge: FloatArray,
    times: NDArray[Any],
    hypotheses: tuple[tuple[Hypothesis, ...], ...],
    indicator: NDArray[np.int8],
) -> Scene:
    return Scene(
        ids=tuple(ids),
        xy=np.column_stack([x, y]).reshape(-1, 2),
        heading=np.asarray(h, dtype=np.float64),
        speed=np.asarray(v, dtype=np.float64),
        std=np.column_stack([sx, sy]).reshape(-1, 2),
        merge_probability=np.asarray(merge, dtype=np.float64),
        times=np.asarray(times, dtype=np.float64),
        hypotheses=hypotheses,
        indicator=np.asarray(indicator, dtype=np.int8),
    )


def _child(rng: np.random.Generator) -> np.random.Generator:
    """An independent generator derived from ``rng``, without advancing ``rng``."""
    try:
        return rng.spawn(1)[0]
    except TypeError:  # a bit generator without a seed sequence: seed one from a draw
        return np.random.default_rng(int(rng.integers(2**63)))
