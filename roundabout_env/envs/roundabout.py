"""``Roundabout-v0``: drive an ego car through a SUMO roundabout.

## Description
The ego starts on an approach ``ego_start`` metres before the ring, with a route to an
exit (random per episode unless ``ego_route`` is given). The agent commands its
acceleration every ``decision_period`` seconds; SUMO's own safety checks are off for the
ego, so it can crash. The other cars are SUMO's, with driver imperfection.

## Action Space
``discrete`` (default): ``Discrete(4)``: 0 brake hard (``-max_decel``), 1 brake
(``-max_decel / 2``), 2 keep speed, 3 accelerate (``max_accel``). ``continuous``:
``Box(-1, 1, (1,), float32)``, the normalised acceleration: ``a * max_accel`` m/s^2 for
``a >= 0``, ``a * max_decel`` for ``a < 0`` (normalised, as stable-baselines3 advises).

## Observation Space
``Box(-inf, inf, (5 + 15 K,), float32)`` (or a ``Dict`` of ``ego`` and ``neighbours``). The
layout is the same in every ``obs_mode``, so one agent can be run under each.

| index | ego feature | unit |
|---|---|---|
| 0 | speed | m/s |
| 1 | distance along the route to the ring (negative once past it) | m |
| 2 | distance along the route to its exit (negative once past it) | m |
| 3 | 1 on the ring or its junctions, else 0 | - |
| 4 | exits it still passes before its own (counts down as it drives past them) | - |

Then for each of the K nearest cars within ``sensor_range`` (nearest first, zeros after):

| offset | neighbour feature | unit |
|---|---|---|
| 0 | present (1) or padding (0) | - |
| 1, 2 | position in the ego's frame (x ahead, y left) | m |
| 3, 4 | cos and sin of its heading relative to the ego's | - |
| 5 | speed | m/s |
| 6, 7 | standard deviation of its x and y | m |
| 8 | probability that it is merging now | - |
| 9-14 | its most likely positions at horizon/3, 2 horizon/3 and horizon, ego frame | m |

- ``truth``: SUMO's states, std 0, merge probability from the ground-truth lane (1 or 0),
  future positions at constant velocity.
- ``measured``: the paper's measurement noise on x, y, heading; speed from the last two
  measurements; std ``xy_std``; merge probability 0.5 (unknown); constant-velocity future.
- ``predicted``: the :class:`~predictor.stack.PredictionStack` run on the noisy
  measurements every SUMO step: the tracker's map-aided UKF estimates and std, CHAMP's
  merge posterior and the forecaster's most likely hypothesis, given each car's entry arm
  and the exits it has passed.

## Rewards
Named terms times weights (``info["rewards"]``): ``progress`` (m driven), ``success``
(reaching the exit), ``collision``, ``time`` (s) and ``harsh_braking`` (s of deceleration
beyond ``harsh_decel``).

## Episode End
Terminated on a collision (``info["collision"]``) or on reaching 20 m into the exit
(``info["is_success"]``); truncated by ``max_episode_steps`` in the spec (120 decisions).

## Info
- ``is_success``, ``collision`` (bool); ``rewards`` (the named terms of this step);
  ``ego_speed`` (m/s); ``time`` (SUMO time, s); ``route`` ((entry arm, exit arm)).
- ``ttc``: ground-truth time to collision, s (``inf`` if none within 5 s): the first
  time the ego's 5 x 1.8 m box and another car's overlap if both hold their velocity
  (0 while they overlap). Computed from SUMO in every mode, for evaluation only.
- ``ego``: a :class:`~roundabout_env.scene.EgoState`: ``xy`` (m), ``heading`` (rad),
  ``speed`` (m/s), ``lane`` (SUMO lane id),
  ``acceleration`` (the commanded m/s^2 of this step), ``entry_point`` (where its entry
  joins the ring, m), ``route_xy`` ((M, 2) centreline of its route from the start of its
  approach lane, m), ``route_position`` and ``ring_position`` (the ego's and the yield
  line's arc length along ``route_xy``, m).
- ``predictions``: a :class:`~roundabout_env.scene.Scene`, what the observation's
  neighbour rows are built from, world frame:
  ``ids``, ``xy`` (N, 2) m, ``heading`` (N,) rad, ``speed`` (N,) m/s, ``std`` (N, 2) m,
  ``merge_probability`` (N,), ``times`` (H,) s after now, and ``hypotheses``: per car a
  tuple of ``(name, probability, mean (H, 2) m)``, most likely first. In ``predicted``
  mode these are the forecaster's route hypotheses; in ``truth`` and ``measured`` one
  constant-velocity hypothesis per car.

## Arguments
See :class:`roundabout_env.config.RoundaboutConfig`; ``gym.make("Roundabout-v0", **options)``.

## Version History
- v0: truth, measured and predicted observations, discrete and continuous actions,
  rgb_array and human rendering, ``info`` with the scene, the ego's route and a
  ground-truth TTC. Later in v0: ego feature 4 counts the exits still to pass (it
  stayed at its start value), and ``predicted`` forecasts use each car's entry arm and
  exits passed.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from predictor.forecast import ForecastParams
from predictor.roadmap import RoadMap, load_sumo_net
from predictor.stack import PredictionStack
from roundabout_env.config import RoundaboutConfig
from roundabout_env.scenarios import get_scenario
from roundabout_env.scene import EgoState, Scene
from roundabout_env.sumo_adapter import (
    SimulationAlreadyRunningError,
    SumoConfig,
    SumoSimulation,
    VehicleStates,
)

EGO = "ego"
EGO_FEATURES = 5
NEIGHBOUR_FEATURES = 15
RING_KINDS = ("ring", "ring_connection", "entry_connection")
#: Every observation component is clipped to +-OBS_BOUND (m, m/s): far beyond any
#: distance in the sensor range or along a route, but finite for the space checks.
OBS_BOUND = 1000.0
#: The box each car is for ``info["ttc"]`` (a passenger car's size; SUMO's types are
#: 4.3-5 m, buses longer), m; and the longest TTC reported, s.
CAR_LENGTH = 5.0
CAR_WIDTH = 1.8
TTC_HORIZON = 5.0


class RoundaboutEnv(gym.Env[Any, Any]):
    """A SUMO roundabout with an ego car (see the module docstring, the user manual)."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 2}  # noqa: RUF012 - gymnasium's API

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        self.config = RoundaboutConfig.from_options(options)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        cfg = self.config
        self._scenario = get_scenario(cfg.scenario)
        self.road: RoadMap = load_sumo_net(self._scenario.net_file)
        self._routes = self.road.od_routes()
        k = cfg.neighbours
        box = spaces.Box(
            -OBS_BOUND, OBS_BOUND, (EGO_FEATURES + NEIGHBOUR_FEATURES * k,), np.float32
        )
        if cfg.obs_format == "box":
            self.observation_space: spaces.Space[Any] = box
        else:
            self.observation_space = spaces.Dict({
                "ego": spaces.Box(-OBS_BOUND, OBS_BOUND, (EGO_FEATURES,), np.float32),
                "neighbours": spaces.Box(
                    -OBS_BOUND, OBS_BOUND, (k, NEIGHBOUR_FEATURES), np.float32
                ),
            })  # fmt: skip
        if cfg.action_type == "discrete":
            self.action_space: spaces.Space[Any] = spaces.Discrete(4)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._sim: SumoSimulation | None = None
        self._closed = False
        self._states: VehicleStates | None = None
        self._window: Any = None  # the matplotlib figure of render_mode "human"
        self._stack: PredictionStack | None = None  # predicted mode

    # ------------------------------------------------------------------ episode
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start a new episode: fresh SUMO, warmed-up traffic, the ego inserted."""
        super().reset(seed=seed)
        if self._closed:
            raise RuntimeError("the environment is closed; make a new one")
        cfg = self.config
        if self._sim is not None:
            self._sim.close()
        sumo_seed = int(self.np_random.integers(0, 2**31 - 1))
        routes = (self._scenario.routes(cfg.density),)
        self._sim = SumoSimulation(
            SumoConfig(self._scenario.net_file, routes, cfg.step_length, cfg.backend)
        )
        try:
            self._sim.start(seed=sumo_seed)
        except SimulationAlreadyRunningError:
            # another environment holds this process's libsumo: run over traci instead,
            # which gives the same traffic (tests/test_sumo_adapter.py), only slower
            self._sim = SumoSimulation(
                SumoConfig(self._scenario.net_file, routes, cfg.step_length, "traci")
            )
            self._sim.start(seed=sumo_seed)
        for _ in range(round(cfg.warmup / cfg.step_length)):
            self._sim.step()  # step(), not step_raw(): it subscribes every departing car
        pairs = sorted(self._routes)
        pair: tuple[int, int]
        if cfg.ego_route is not None:
            if cfg.ego_route not in self._routes:
                raise ValueError(
                    f"ego_route {cfg.ego_route} is not a route of {cfg.scenario!r}: {pairs}"
                )
            pair = cfg.ego_route
        else:
            pair = pairs[int(self.np_random.integers(len(pairs)))]
        self._route_pair = pair
        edges = self._routes[pair]
        approach = self.road.lanes[f"{edges[0]}_0"]
        start = max(0.0, approach.length - cfg.ego_start)
        self._sim.add_ego(edges, vehicle_id=EGO, depart_pos=start, depart_speed=8.0)
        states = self._sim.step()
        for _ in range(100):
            if EGO in states.ids:
                break
            states = self._sim.step()
        else:
            raise RuntimeError("SUMO could not insert the ego car (its start stayed blocked)")
        self._states = states
        self._speed = float(states.speed[states.index(EGO)])
        # frames show the ring and the ego from its start on
        start_gap = float(np.hypot(*(states.xy[states.index(EGO)] - self.road.centre)))
        self._view = max(2.6 * self.road.ring_radius + 10.0, start_gap + 15.0)
        self._progress = 0.0
        chain = self._route_lanes(edges)
        self._to_ring, self._to_exit = self._route_lengths(chain, start)
        self._exit_marks = self._exits_on_route(chain) - start
        self._entry_point = self._entry_point_of(f"{edges[0]}_0")
        self._route_xy = self._route_polyline(chain)
        self._start = start
        self._accel = 0.0
        self._steps = 0
        self._exit_arm = pair[1]
        self._rng_noise = np.random.default_rng(int(self.np_random.integers(0, 2**31 - 1)))
        self._noise_std = np.array([cfg.xy_std, cfg.xy_std, cfg.heading_std])
        self._last_meas: dict[str, tuple[float, float]] = {}
        if cfg.obs_mode == "predicted":
            if self._stack is None:  # built once: its map tables and route cache are kept
                self._stack = PredictionStack(
                    self.road, cfg.step_length, forecast_params=ForecastParams(horizon=cfg.horizon)
                )
            else:
                self._stack.reset()
            self._sense(states)
        obs, info = self._observe(), self._info(False, False, {})
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Apply the acceleration for one decision period."""
        if self._closed:
            raise RuntimeError("step() after close(); make a new environment")
        if self._sim is None or self._states is None:
            raise RuntimeError("call reset() before step()")
        accel = self._accel = self._acceleration(action)
        cfg = self.config
        collided = False
        arrived = False
        driven = 0.0
        for _ in range(cfg.substeps):
            self._speed = float(np.clip(self._speed + accel * cfg.step_length, 0.0, cfg.max_speed))
            self._sim.set_ego_speed(self._speed)
            states = self._sim.step()
            if EGO in self._sim.colliding_vehicles():
                collided = True
            if EGO not in states.ids:
                arrived = not collided
                break
            self._states = states
            driven += float(states.speed[states.index(EGO)]) * cfg.step_length
            if cfg.obs_mode == "predicted":
                self._sense(states)
            if collided:
                break
        self._progress += driven
        self._steps += 1
        success = arrived or (not collided and self._progress >= self._to_exit + 20.0)
        w = cfg.reward
        terms = {
            "progress": w.progress * driven,
            "success": w.success * float(success),
            "collision": w.collision * float(collided),
            "time": w.time * cfg.decision_period,
            "harsh_braking": w.harsh_braking * cfg.decision_period * float(-accel > w.harsh_decel),
        }
        obs, info = self._observe(), self._info(success, collided, terms)
        if self.render_mode == "human":
            self.render()
        return obs, float(sum(terms.values())), bool(collided or success), False, info

    def close(self) -> None:
        """End SUMO. The environment cannot be used afterwards."""
        if self._sim is not None:
            self._sim.close()
            self._sim = None
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window)
            self._window = None
        self._closed = True

    # ------------------------------------------------------------------ helpers
    def _acceleration(self, action: Any) -> float:
        cfg = self.config
        if cfg.action_type == "discrete":
            if isinstance(action, np.ndarray) and action.shape == ():
                action = action.item()
            if (
                isinstance(action, bool)
                or not isinstance(action, (int, np.integer))
                or not 0 <= int(action) < 4
            ):
                raise ValueError(
                    "action must be an int in 0..3 (brake hard, brake, keep, accelerate), "
                    f"got {action!r}"
                )
            return (-cfg.max_decel, -cfg.max_decel / 2.0, 0.0, cfg.max_accel)[int(action)]
        arr = np.asarray(action, dtype=np.float64).reshape(-1)
        if arr.shape != (1,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"action must be one finite acceleration (shape (1,)), got {action!r}")
        if not (-1.0 - 1e-6 <= arr[0] <= 1.0 + 1e-6):
            raise ValueError(f"action {arr[0]:g} is outside [-1, 1] (the normalised acceleration)")
        a = float(np.clip(arr[0], -1.0, 1.0))
        return a * cfg.max_accel if a >= 0 else a * cfg.max_decel

    def _route_lanes(self, edges: tuple[str, ...]) -> list[str]:
        """The ego's lanes in order: approach, junction lanes, ring lanes, ..., exit."""
        road = self.road
        prev = f"{edges[0]}_0"
        chain = [prev]
        for edge in edges[1:]:
            nxt = f"{edge}_0"
            for c in road.connections:
                if c.from_lane == prev and c.to_lane == nxt:
                    chain += c.via
                    break
            chain.append(nxt)
            prev = nxt
        return chain

    def _route_lengths(self, chain: list[str], start: float) -> tuple[float, float]:
        """Route distance from the ego's start to the ring and to the start of its exit, m."""
        lanes = self.road.lanes
        return lanes[chain[0]].length - start, sum(lanes[v].length for v in chain[:-1]) - start

    def _exits_on_route(self, chain: list[str]) -> NDArray[np.float64]:
        """Where the route passes each exit it does not take (m from its approach lane's start).

        That is the start of each stretch of ring junction lanes, where the exit branches off.
        """
        lanes = self.road.lanes
        marks, pos, prev = [], 0.0, ""
        for lane_id in chain:
            kind = lanes[lane_id].kind
            if kind == "ring_connection" and prev != "ring_connection":
                marks.append(pos)
            pos += lanes[lane_id].length
            prev = kind
        return np.array(marks, dtype=np.float64)

    def _route_polyline(self, chain: list[str]) -> NDArray[np.float64]:
        """Centreline of the ego's route (world m), from the start of its approach lane."""
        pts = np.vstack([self.road.lanes[v].shape for v in chain]).astype(np.float64)
        keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])
        out: NDArray[np.float64] = pts[keep]
        return out

    def _time_to_collision(self, s: VehicleStates) -> float:
        """Ground-truth time (s) until the ego's box and another car's box first overlap.

        Both cars hold their current velocity; each is a CAR_LENGTH x CAR_WIDTH rectangle,
        and the other car's rectangle is taken into the ego's frame as the box that bounds
        it there (so a car passing in the opposite lane, 3 m to the side, never counts, and
        one crossing at right angles does). ``inf`` when no box overlap comes within
        TTC_HORIZON. Computed from SUMO's states in every mode: a safety metric for
        evaluation, not something the agent observes.
        """
        e = s.index(EGO)
        others = np.array([i for i in range(len(s.ids)) if i != e], dtype=int)
        if not len(others):
            return math.inf
        c, sn = math.cos(s.heading[e]), math.sin(s.heading[e])
        vel = s.speed[:, None] * np.column_stack([np.cos(s.heading), np.sin(s.heading)])
        d = s.xy[others] - s.xy[e]
        w = vel[others] - vel[e]
        px, py = c * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + c * d[:, 1]
        vx, vy = c * w[:, 0] + sn * w[:, 1], -sn * w[:, 0] + c * w[:, 1]
        rel = s.heading[others] - s.heading[e]
        half_l, half_w = CAR_LENGTH / 2.0, CAR_WIDTH / 2.0
        hx = half_l + half_l * np.abs(np.cos(rel)) + half_w * np.abs(np.sin(rel))
        hy = half_w + half_l * np.abs(np.sin(rel)) + half_w * np.abs(np.cos(rel))
        enter = np.zeros(len(others))
        leave = np.full(len(others), np.inf)
        for p, v, h in ((px, vx, hx), (py, vy, hy)):  # slab method, one axis at a time
            with np.errstate(divide="ignore", invalid="ignore"):
                t1, t2 = (-h - p) / v, (h - p) / v
            still = np.abs(v) < 1e-9
            lo = np.where(still, np.where(np.abs(p) < h, -np.inf, np.inf), np.minimum(t1, t2))
            hi = np.where(still, np.where(np.abs(p) < h, np.inf, -np.inf), np.maximum(t1, t2))
            enter, leave = np.maximum(enter, lo), np.minimum(leave, hi)
        hit = (enter <= leave) & (leave >= 0.0) & (enter <= TTC_HORIZON)
        return float(enter[hit].min()) if hit.any() else math.inf

    def _sense(self, states: VehicleStates) -> None:
        """Feed the prediction stack with the noisy measurements of the cars in range."""
        cfg = self.config
        e = states.index(EGO)
        d = states.xy - states.xy[e]
        in_range = np.hypot(d[:, 0], d[:, 1]) <= cfg.sensor_range
        in_range[e] = False
        near = np.flatnonzero(in_range)
        noise = self._rng_noise.standard_normal((len(near), 3)) * self._noise_std
        z = np.column_stack([states.xy[near], states.heading[near]]) + noise
        assert self._stack is not None
        self._stack.step(states.time, [states.ids[i] for i in near], z)

    def _observe(self) -> Any:
        cfg = self.config
        s = self._states
        assert s is not None
        e = s.index(EGO)
        ex, ey, eh = s.xy[e, 0], s.xy[e, 1], s.heading[e]
        lane = self.road.lanes.get(s.lane[e])
        on_ring = float(lane is not None and lane.kind in RING_KINDS)
        ego = np.array([s.speed[e], self._to_ring - self._progress, self._to_exit - self._progress,
                        on_ring, self._exits_left()], dtype=np.float64)  # fmt: skip
        feats = self._neighbour_table(s, ex, ey, eh)
        k = cfg.neighbours
        table = np.zeros((k, NEIGHBOUR_FEATURES))
        if len(feats):
            order = np.argsort(np.hypot(feats[:, 1], feats[:, 2]))[:k]
            table[: len(order)] = feats[order]
        ego = np.clip(ego, -OBS_BOUND, OBS_BOUND)
        table = np.clip(table, -OBS_BOUND, OBS_BOUND)
        if cfg.obs_format == "box":
            return np.concatenate([ego, table.ravel()]).astype(np.float32)
        return {"ego": ego.astype(np.float32), "neighbours": table.astype(np.float32)}

    def _exits_left(self) -> float:
        """Exits the ego still passes before its own: those whose branch point is ahead."""
        return float(np.count_nonzero(self._exit_marks > self._progress))

    def _neighbour_table(
        self, s: VehicleStates, ex: float, ey: float, eh: float
    ) -> NDArray[np.float64]:
        """Observation rows of every car in range (ego frame), from :meth:`_scene`."""
        scene = self._scene = self._scene_now(s, ex, ey)
        n = len(scene.ids)
        if not n:
            return np.zeros((0, NEIGHBOUR_FEATURES))
        c, sn = math.cos(eh), math.sin(eh)

        def frame(
            px: NDArray[np.float64], py: NDArray[np.float64]
        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            dx, dy = px - ex, py - ey
            return c * dx + sn * dy, -sn * dx + c * dy

        times = scene.times
        steps = [int(np.argmin(np.abs(times - self.config.horizon * k / 3.0))) for k in (1, 2, 3)]
        fut = np.array([hyps[0][2][steps] for hyps in scene.hypotheses])  # (N, 3, 2)
        x, y = scene.xy[:, 0], scene.xy[:, 1]
        rx, ry = frame(x, y)
        fx, fy = frame(fut[..., 0], fut[..., 1])
        rel = scene.heading - eh
        sx, sy = scene.std[:, 0], scene.std[:, 1]
        cols = [np.ones(n), rx, ry, np.cos(rel), np.sin(rel), scene.speed, sx, sy]
        cols += [scene.merge_probability]
        cols += [fx[:, 0], fy[:, 0], fx[:, 1], fy[:, 1], fx[:, 2], fy[:, 2]]
        return np.column_stack(cols)

    def _scene_now(self, s: VehicleStates, ex: float, ey: float) -> Scene:
        """What the ego knows of the cars in range, in world coordinates (``info``)."""
        cfg = self.config
        dt = 0.1
        times = dt * np.arange(1, round(cfg.horizon / dt) + 1)
        if cfg.obs_mode == "predicted":
            stack = self._stack
            assert stack is not None and stack.frame is not None and stack.forecaster is not None
            est = stack.frame
            ids = est.ids
            x, y, h, v = est.x[:, 0], est.x[:, 1], est.x[:, 2], est.x[:, 3]
            sx, sy = np.sqrt(est.P[:, 0, 0]), np.sqrt(est.P[:, 1, 1])
            merge = est.merge_probability
            hyps = stack.forecast(est)
            self._last_forecast = (est.x.copy(), est.P.copy(), hyps, merge)
            fp = stack.forecaster.params
            times = fp.dt * np.arange(1, fp.steps + 1)
            hypotheses = tuple(
                tuple((hy.name, float(hy.probability), hy.mean) for hy in car) for car in hyps
            )
        else:
            idx = [
                i
                for i, vid in enumerate(s.ids)
                if vid != EGO and np.hypot(s.xy[i, 0] - ex, s.xy[i, 1] - ey) <= cfg.sensor_range
            ]
            ids = tuple(s.ids[i] for i in idx)
            x, y, h, v = (s.xy[idx, 0].copy(), s.xy[idx, 1].copy(), s.heading[idx].copy(),
                          s.speed[idx].copy())  # fmt: skip
            sx = sy = np.zeros(len(idx))
            if cfg.obs_mode == "truth":
                merge = np.array([
                    float(self.road.lanes[s.lane[i]].policy == "merge")
                    if s.lane[i] in self.road.lanes
                    else 0.0
                    for i in idx
                ])  # fmt: skip
            else:
                noise = self._rng_noise.standard_normal((len(idx), 3)) * np.array(
                    [cfg.xy_std, cfg.xy_std, cfg.heading_std]
                )
                x, y, h = x + noise[:, 0], y + noise[:, 1], h + noise[:, 2]
                for j, car in enumerate(ids):
                    prev = self._last_meas.get(car)
                    v[j] = (
                        math.hypot(x[j] - prev[0], y[j] - prev[1]) / cfg.decision_period
                        if prev
                        else 0.0
                    )
                self._last_meas = {car: (x[j], y[j]) for j, car in enumerate(ids)}
                sx = sy = np.full(len(idx), cfg.xy_std)
                merge = np.full(len(idx), 0.5)
            cv = np.stack(
                [x[:, None] + (v * np.cos(h))[:, None] * times,
                 y[:, None] + (v * np.sin(h))[:, None] * times], axis=-1,
            )  # fmt: skip
            hypotheses = tuple((("constant velocity", 1.0, cv[j]),) for j in range(len(idx)))
        return Scene(
            ids=ids,
            xy=np.column_stack([x, y]).reshape(-1, 2),
            heading=np.asarray(h, dtype=np.float64),
            speed=np.asarray(v, dtype=np.float64),
            std=np.column_stack([sx, sy]).reshape(-1, 2),
            merge_probability=np.asarray(merge, dtype=np.float64),
            times=np.asarray(times, dtype=np.float64),
            hypotheses=hypotheses,
        )

    def _info(self, success: bool, collision: bool, terms: dict[str, float]) -> dict[str, Any]:
        s = self._states
        assert s is not None
        return {
            "is_success": bool(success),
            "collision": bool(collision),
            "rewards": dict(terms),
            "ego_speed": float(self._speed),
            "time": float(s.time),
            "route": tuple(int(a) for a in self._route_pair),
            "ttc": self._time_to_collision(s),
            "ego": self._ego_info(),
            "predictions": self._scene,
        }

    def _ego_info(self) -> EgoState:
        s = self._states
        assert s is not None
        e = s.index(EGO)  # _states is the last step the ego was on the road
        return EgoState(
            xy=s.xy[e].copy(),
            heading=float(s.heading[e]),
            speed=float(s.speed[e]),
            lane=s.lane[e],
            acceleration=float(self._accel),
            entry_point=self._entry_point.copy(),
            route_xy=self._route_xy.copy(),
            route_position=float(self._start + self._progress),
            ring_position=float(self._start + self._to_ring),
        )

    def _entry_point_of(self, approach: str) -> NDArray[np.float64]:
        """Where the entry from lane ``approach`` joins the ring (world m)."""
        for c in self.road.connections:
            if c.from_lane == approach and c.kind == "entry_connection" and c.via:
                end: NDArray[np.float64] = self.road.lanes[c.via[-1]].shape[-1].copy()
                return end
        raise RuntimeError(f"lane {approach!r} has no entry onto the ring")

    def render(self) -> NDArray[np.uint8] | None:
        """Draw the scene: lanes, cars, the ego in blue.

        In ``predicted`` mode also each tracked car's 95% position ellipse and its forecast
        hypotheses (width by probability), green for lane keep and red for merge (CHAMP).
        ``rgb_array`` returns an (H, W, 3) uint8 array; ``human`` draws into a matplotlib
        window (kept between calls, refreshed at ``render_fps``) and returns None; reset
        and step call it themselves in that mode, as Gymnasium prescribes.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; use render_mode='rgb_array'")
            return None
        if self.render_mode == "human":
            import matplotlib.pyplot as plt

            if self._window is None or not plt.fignum_exists(self._window.number):
                self._window = plt.figure(figsize=(6, 6))
            self._window.clf()
            self._draw(self._window)
            plt.pause(1.0 / self.metadata["render_fps"])
            return None
        import io

        from roundabout_env.plotting import new_figure

        fig = new_figure(5.0, dpi=80)
        self._draw(fig)
        buf = io.BytesIO()
        fig.savefig(buf, format="rgba", dpi=fig.dpi)
        width, height = fig.canvas.get_width_height()
        rgba = np.frombuffer(buf.getvalue(), dtype=np.uint8).reshape(height, width, 4)
        out: NDArray[np.uint8] = rgba[..., :3].copy()
        return out

    def _draw(self, fig: Any) -> None:
        from roundabout_env.plotting import POLICY_COLOURS, covariance_ellipse, frame_roundabout

        s = self._states
        ax = fig.add_subplot()
        ax.set_axis_off()
        view = getattr(self, "_view", 2.6 * self.road.ring_radius + 10.0)
        frame_roundabout(ax, self.road, view, centrelines=False)
        if s is None:
            return
        others = [i for i, v in enumerate(s.ids) if v != EGO]
        ax.plot(s.xy[others, 0], s.xy[others, 1], "s", color="#555555", ms=4)
        forecast = getattr(self, "_last_forecast", None)
        if self.config.obs_mode == "predicted" and forecast is not None:
            x, p, hyps, merge = forecast
            for i in range(len(x)):
                colour = POLICY_COLOURS["merge" if merge[i] > 0.5 else "lane_keep"]
                ax.add_patch(covariance_ellipse(x[i, :2], p[i, :2, :2], colour))
                for h in hyps[i]:
                    alpha, width = 0.3 + 0.7 * h.probability, 0.5 + 2.0 * h.probability
                    ax.plot(h.mean[:, 0], h.mean[:, 1], color=colour, alpha=alpha, lw=width)
        if EGO in s.ids:
            ax.plot(*s.xy[s.index(EGO)], "s", color="#1f77b4", ms=6)
        ax.text(0.02, 0.98, f"{self.config.scenario}, {self.config.obs_mode}: t = {s.time:.1f} s",
                transform=ax.transAxes, va="top", fontsize=9)  # fmt: skip
        # a 20 m scale bar and a legend of the marks
        x0, x1 = ax.get_xlim()
        y0, y1 = ax.get_ylim()
        bx, by = x1 - 0.05 * (x1 - x0) - 20.0, y0 + 0.04 * (y1 - y0)
        ax.plot([bx, bx + 20.0], [by, by], color="k", lw=2)
        ax.text(bx + 10.0, by + 0.015 * (y1 - y0), "20 m", ha="center", va="bottom", fontsize=7)
        from matplotlib.lines import Line2D

        marks = [
            Line2D([], [], ls="", marker="s", color="#1f77b4", ms=6, label="ego"),
            Line2D([], [], ls="", marker="s", color="#555555", ms=4, label="other cars"),
            Line2D([], [], ls="", marker="+", color="0.5", ms=6, label="ring centre"),
        ]
        if self.config.obs_mode == "predicted":
            for pol in ("lane_keep", "merge"):
                name = pol.replace("_", " ")
                marks.append(Line2D([], [], color=POLICY_COLOURS[pol], lw=1.5,
                                    label=f"CHAMP {name}: forecast, 95% ellipse"))  # fmt: skip
        ax.legend(handles=marks, loc="upper right", fontsize=6, framealpha=0.8)
