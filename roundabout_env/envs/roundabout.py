"""``Roundabout-v0``: the environment, composed of its parts (see :class:`RoundaboutEnv`).

The parts, each in its own module of this package: ``traffic`` (SUMO's lifecycle),
``route`` (the ego's route), ``actions`` (the action space and decoding), ``perception``
(one per observation mode: SUMO's states to a Scene), ``observation`` (the observation
space and encoding), ``rewards`` (reward terms and the episode's end), ``ttc`` (time to
collision) and ``render`` (frames).
"""

from __future__ import annotations

import copy
import threading
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from predictor.roadmap import RoadMap
from roundabout_env.config import ConfigError, RoundaboutConfig
from roundabout_env.envs.actions import ActionDecoder
from roundabout_env.envs.decision import decision_features
from roundabout_env.envs.observation import ObservationEncoder
from roundabout_env.envs.perception import Percept, Perception
from roundabout_env.envs.render import Renderer
from roundabout_env.envs.rewards import reached_exit, reward_terms, terminated
from roundabout_env.envs.route import EgoRoute, distance_to_ring
from roundabout_env.envs.traffic import EGO, EgoStartBlockedError, insert_ego, start_traffic
from roundabout_env.envs.ttc import time_to_collision
from roundabout_env.envs.world import RECENT_WORLDS, World, fixed_scenario, load_world
from roundabout_env.scenarios import Scenario
from roundabout_env.scenarios.generated import GeneratedRoundabout
from roundabout_env.scene import EgoState
from roundabout_env.sumo_adapter import SumoSimulation, VehicleStates

#: Traffic draws a reset tries when the ego's start stays blocked (a queue back to it, now
#: and then in dense traffic) before it gives up. The first draw is the seed's traffic, so
#: an episode whose start is free is the same with or without the retries.
START_TRIES = 3


class RoundaboutEnv(gym.Env[Any, Any]):
    """``Roundabout-v0``: drive an ego car through a SUMO roundabout.

    ## Description
    The roundabout is a shipped ``scenario`` (``paper`` by default), the user's own SUMO
    net (``net_file``, optionally with ``route_file``; else traffic generated from its
    topology), or, with ``scenario="random"`` (``RoundaboutRandom-v0``), a new generated
    roundabout every episode (:mod:`roundabout_env.scenarios.generated` documents the
    distribution; ``reset(seed=s)`` always draws the same one). The ego's routes are
    every (entry arm, exit arm) pair of the net's arms.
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
    ``Box(-inf, inf, (8 + 17 K,), float32)`` (or a ``Dict`` of ``ego`` and ``neighbours``). The
    layout is the same in every ``obs_mode``, so one agent can be run under each. With
    ``decision_features=False`` it is the layout of before, ``5 + 15 K`` (ego features 0-4,
    neighbour features 0-14); ``neighbour_intent`` adds one more column to each row.

    | index | ego feature | unit |
    |---|---|---|
    | 0 | speed | m/s |
    | 1 | distance along the route to the ring (negative once past it) | m |
    | 2 | distance along the route to its exit (negative once past it) | m |
    | 3 | 1 on the ring or its junctions, else 0 | - |
    | 4 | exits it still passes before its own (counts down as it drives past them) | - |
    | 5 | time to its yield line under the go plan (0 once past) | s |
    | 6 | time to its entry point under the go plan (0 once past) | s |
    | 7 | braking margin: distance to the yield line less the distance to stop at 2.5 m/s^2 | m |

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
    | 15 | time it reaches the ego's entry point under its most likely hypothesis (10: never) | s |
    | 16 | probability that it reaches the entry point before the ego under the go plan | - |
    | 17 | with ``neighbour_intent``: P(it leaves before the ego's entry), see below | - |

    Features 5-7 and 15-16 are the **decision features** (:mod:`roundabout_env.envs.decision`,
    which defines them exactly): the go plan accelerates at 2 m/s^2 to 9 m/s from the ego's
    speed now; a car reaches the entry point when its hypothesis comes within 3.5 m of it;
    the probability sums the car's hypotheses that do so before the ego would. They come
    from each mode's own scene: the forecaster's route hypotheses in ``predicted``, one
    constant-velocity hypothesis in ``truth`` and ``measured``. Once the ego is past its
    entry point every car's time is 10 and its probability 0.

    With ``neighbour_intent`` a row has one more feature (the last): the probability that the car
    leaves the ring before the ego's entry (or is past it, or more than 60 m of route from
    it), summed over its route hypotheses (``Scene.leave_probability``); 1 once the ego is
    past its entry. ``predicted``: the stack's hypotheses (entry arm, exits passed,
    indicator); ``truth`` and ``measured``: the geometric prior of the car's lane.

    - ``truth``: SUMO's states, std 0, merge probability from the ground-truth lane (1 or 0),
      future positions at constant velocity.
    - ``measured``: the paper's measurement noise on x, y, heading; speed from the last two
      measurements; std ``xy_std``; merge probability 0.5 (unknown); constant-velocity future.
    - ``predicted``: the :class:`~predictor.stack.PredictionStack` run on the noisy
      measurements every SUMO step: the tracker's map-aided UKF estimates and std, CHAMP's
      merge posterior and the forecaster's most likely hypothesis, given each car's entry arm,
      the exits it has passed and its sensed turn indicator. The forecasts are of the whole
      scene: each car follows the cars ahead of it and yields at its entry to the ring
      traffic, the ego on its own route included (:class:`~predictor.forecast.ForecastParams`).
      A car appears once the tracker has 8 measurements of it (0.8 s): right after
      ``reset()`` the scene is empty, and a car entering the sensor range shows 0.8 s
      later.

    ## Rewards
    Named terms times weights (``info["rewards"]``): ``progress`` (m driven), ``success``
    (reaching the exit), ``collision``, ``time`` (s) and ``harsh_braking`` (s of deceleration
    beyond ``harsh_decel``).

    ## Episode End
    Terminated on a collision (``info["collision"]``) or on reaching 20 m into the exit
    (``info["is_success"]``); truncated by ``max_episode_steps`` in the spec (120 decisions,
    180 on ``RoundaboutRandom-v0``).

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
    ``env.unwrapped.road`` is the current roundabout's map and ``env.unwrapped.scenario``
    its files (with ``scenario="random"``: after the first ``reset()``).

    ## Version History
    - v0: truth, measured and predicted observations, discrete and continuous actions,
      rgb_array and human rendering, ``info`` with the scene, the ego's route and a
      ground-truth TTC. Later in v0: ego feature 4 counts the exits still to pass (it
      stayed at its start value), and ``predicted`` forecasts use each car's entry arm and
      exits passed. Then: arms are numbered by one rule on every net (counter-clockwise
      from west, ``docs/conventions.md``), so on ``RoundaboutTwoLane-v0`` an
      ``ego_route`` names other directions than before (its old arm k is now k + 1 mod 4);
      ``rgb_array`` frames are 640 x 768 with the episode time, a legend and a view that
      follows the ego. Then: ``net_file`` / ``route_file`` (any SUMO roundabout net) and
      ``RoundaboutRandom-v0``; an ego route on an approach of several edges starts on
      the edge ``ego_start`` before the ring (it started on the first edge). Then: the
      decision features, on by default (``decision_features=False``: the layout of before;
      ``roundabout evaluate`` gives models trained before them that layout).

    The parts are in the modules of :mod:`roundabout_env.envs`.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 2}  # noqa: RUF012 - gymnasium's API

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        self.config = cfg = RoundaboutConfig.from_options(options)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self._encoder = ObservationEncoder(
            cfg.neighbours, cfg.horizon, cfg.obs_format, cfg.neighbour_intent,
            cfg.decision_features,
        )  # fmt: skip
        self._actions = ActionDecoder(cfg.action_type, cfg.max_accel, cfg.max_decel)
        self.observation_space = self._encoder.space
        self.action_space = self._actions.space
        self._renderer = Renderer(
            None, "", cfg.obs_mode, render_mode, self.metadata["render_fps"], cfg.sensor_range
        )
        #: The roundabout of the current episode; with ``scenario="random"`` the last
        #: few drawn are kept by name, so a roundabout drawn again is not loaded again.
        self._world: World | None = None
        self._recent: dict[str, World] = {}
        #: (key, thread, result) of the generated roundabout being built in the background
        self._ahead: tuple[str, threading.Thread, list[World]] | None = None
        self._resets = 0
        if not cfg.is_random:
            self._enter(load_world(cfg, fixed_scenario(cfg)))
            self._check_routes()
        self._sim: SumoSimulation | None = None
        self._closed = False
        #: The last states with the ego on the road and what was perceived of them: what
        #: render() draws.
        self._states: VehicleStates | None = None
        self._percept: Percept | None = None

    @property
    def road(self) -> RoadMap:
        """The map of the current roundabout."""
        return self._current.road

    @property
    def scenario(self) -> Scenario:
        """The current roundabout: its name, net and route files."""
        return self._current.scenario

    @property
    def _current(self) -> World:
        if self._world is None:
            raise RuntimeError(
                "scenario='random' draws its roundabout at reset(); call reset() first"
            )
        return self._world

    @property
    def _routes(self) -> dict[tuple[int, int], tuple[str, ...]]:
        return self._current.routes

    @property
    def _perception(self) -> Perception:
        return self._current.perception

    @property
    def _stack(self) -> Any:
        """The prediction stack of ``predicted`` mode, else None."""
        return getattr(self._perception, "stack", None)

    def _enter(self, world: World) -> None:
        """Make ``world`` the current roundabout (its map also the renderer's)."""
        self._world = world
        road, label = world.road, world.scenario.name
        if self.config.is_random:
            label = f"generated roundabout (radius {road.ring_radius:.0f} m, {len(road.arms)} arms)"
        self._renderer.road, self._renderer.scenario = road, label

    def _check_routes(self) -> None:
        """ConfigError for an ``ego_route`` the net lacks or an approach too short."""
        cfg, world = self.config, self._current
        name = world.scenario.name
        if cfg.ego_route is not None and cfg.ego_route not in world.routes:
            raise ConfigError(
                f"option 'ego_route': {cfg.ego_route} is not a route of {name!r}; "
                f"its routes (entry arm, exit arm): {sorted(world.routes)}"
            )
        pairs = [cfg.ego_route] if cfg.ego_route is not None else sorted(world.routes)
        short = {}
        for pair in pairs:
            length = distance_to_ring(world.road, world.routes[pair])
            if length < cfg.ego_start:
                short[pair[0]] = length
        if short:
            worst = min(short.values())
            arms = ", ".join(f"arm {a} ({d:.0f} m)" for a, d in sorted(short.items()))
            raise ConfigError(
                f"option 'ego_start': the ego starts {cfg.ego_start:g} m before the ring, but "
                f"on {name!r} the approach of {arms} is shorter; give ego_start={int(worst)} "
                "or less, or an ego_route from another arm"
            )

    def _draw_world(self) -> None:
        """Draw this episode's generated roundabout (``scenario="random"``) and enter it.

        The one an unseeded reset draws was built and loaded while the previous episode
        ran (:meth:`_prefetch_world`); a seeded reset that draws another one builds its
        own (about 0.15 s, once per machine: see the cache) and leaves the background
        build to finish on its own (waiting for it cost 17 ms a reset).
        """
        drawn = self.config.random_roundabout.draw(self.np_random)
        if self._ahead is not None:
            key, thread, done = self._ahead
            if key == drawn.key:
                thread.join()
            if not thread.is_alive():
                self._ahead = None
                if done:
                    self._recent[key] = done[0]
        world = self._recent.pop(drawn.key, None)
        if world is None:
            world = load_world(self.config, Scenario.generated(drawn))
        self._recent[drawn.key] = world
        while len(self._recent) > RECENT_WORLDS:
            self._recent.pop(next(iter(self._recent)))
        self._enter(world)

    def _prefetch_world(self) -> None:
        """Build the roundabout an unseeded next ``reset()`` will draw, in the background.

        Called at the end of ``reset()``: from then on the generator is not used until the
        next reset, so a copy of it draws what that reset will. One build at a time; the
        thread only fills its own list, which the next reset reads once it has ended.
        """
        if self._ahead is not None:
            return  # an earlier one is still being built
        upcoming = self.config.random_roundabout.draw(copy.deepcopy(self.np_random))
        if upcoming.key not in self._recent:
            done: list[World] = []
            thread = threading.Thread(target=self._load_ahead, args=(upcoming, done), daemon=True)
            self._ahead = (upcoming.key, thread, done)
            thread.start()

    def _load_ahead(self, drawn: GeneratedRoundabout, done: list[World]) -> None:
        """Build and load ``drawn`` into ``done`` (the next episode's, probably)."""
        try:
            done.append(load_world(self.config, Scenario.generated(drawn)))
        except Exception:  # the next reset builds it again, and raises there
            return

    @property
    def _window(self) -> Any:
        """The matplotlib figure of render_mode ``human`` (None before the first frame)."""
        return self._renderer.window

    # ------------------------------------------------------------------ episode
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start a new episode: fresh SUMO, warmed-up traffic, the ego inserted.

        If the ego's start stays blocked for 10 s, the traffic is drawn again (the next
        SUMO seed from the env's generator, the same ego route), :data:`START_TRIES` draws
        in all: in ``RoundaboutDense-v0`` a queue reaching back to the ego's start had
        stopped a DAgger run after some hundreds of episodes. On a net whose arm stays
        jammed every time, the last draw's error is raised.
        """
        super().reset(seed=seed)
        if self._closed:
            raise RuntimeError("the environment is closed; make a new one")
        cfg = self.config
        if self._sim is not None:
            self._sim.close()
            self._sim = None
        if cfg.is_random:
            self._draw_world()
        sumo_seed = int(self.np_random.integers(0, 2**31 - 1))
        self._sim = start_traffic(self.scenario, cfg, sumo_seed)
        pairs = sorted(self._routes)
        pair: tuple[int, int]
        if cfg.ego_route is not None:
            pair = cfg.ego_route
        else:
            pair = pairs[int(self.np_random.integers(len(pairs)))]
        self._route = EgoRoute.build(self.road, pair, self._routes[pair], cfg.ego_start)
        for tries in range(1, START_TRIES + 1):
            try:
                states = insert_ego(self._sim, self._route.edges, self._route.start)
                break
            except EgoStartBlockedError as exc:
                # a queue reached back to the ego's start: other traffic, the same route
                self._sim.close()
                self._sim = None
                if tries == START_TRIES:
                    raise EgoStartBlockedError(f"{exc} ({tries} traffic draws tried)") from exc
                sumo_seed = int(self.np_random.integers(0, 2**31 - 1))
                self._sim = start_traffic(self.scenario, cfg, sumo_seed)
        self._speed = float(states.speed[states.index(EGO)])
        self._progress = 0.0
        self._accel = 0.0
        self._t0 = float(states.time)
        rng = np.random.default_rng(int(self.np_random.integers(0, 2**31 - 1)))
        self._perception.ego_route = tuple(int(a) for a in pair)  # the others react to it
        self._perception.reset(rng, states)
        if cfg.is_random and (seed is None or self._resets == 0):
            # a training loop resets without a seed after its first reset: build ahead;
            # an evaluation seeds every reset, and would only wait for builds it discards
            self._prefetch_world()
        self._resets += 1
        return self._outcome(states, False, False, {})

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Apply the acceleration for one decision period."""
        if self._closed:
            raise RuntimeError("step() after close(); make a new environment")
        if self._sim is None or self._states is None:
            raise RuntimeError("call reset() before step()")
        accel = self._accel = self._actions.acceleration(action)
        cfg = self.config
        states = self._states
        collided = arrived = False
        driven = 0.0
        speeds, speed = [], self._speed
        for _ in range(cfg.substeps):
            speed = float(np.clip(speed + accel * cfg.step_length, 0.0, cfg.max_speed))
            speeds.append(speed)
        # the whole period in one call: one round trip where SUMO runs in a helper process
        for k, (now, hit) in enumerate(self._sim.drive_ego(speeds)):
            self._speed = speeds[k]
            if EGO in hit:
                collided = True
            if EGO not in now.ids:
                arrived = not collided
                break
            states = now
            driven += float(states.speed[states.index(EGO)]) * cfg.step_length
            self._perception.feed(states)
            if collided:
                break
        if arrived:
            self._progress += driven
        else:
            self._progress = self._route.progress_of(self._front(states), self._progress + driven)
        success = reached_exit(arrived, collided, self._progress, self._route.to_exit)
        terms = reward_terms(cfg.reward, driven=driven, success=success, collided=collided,
                             period=cfg.decision_period, accel=accel)  # fmt: skip
        obs, info = self._outcome(states, success, collided, terms)
        return obs, float(sum(terms.values())), terminated(success, collided), False, info

    def close(self) -> None:
        """End SUMO. The environment cannot be used afterwards."""
        if self._sim is not None:
            self._sim.close()
            self._sim = None
        if self._ahead is not None:
            self._ahead[1].join()
            self._ahead = None
        self._renderer.close()
        self._closed = True

    # ------------------------------------------------------------------ helpers
    def _outcome(
        self, states: VehicleStates, success: bool, collided: bool, terms: dict[str, float]
    ) -> tuple[Any, dict[str, Any]]:
        """Observation and info of ``states`` (the last with the ego on the road)."""
        percept = self._perception.sense(states)
        self._states, self._percept = states, percept
        ego = self._ego_state(states)
        features = self._route.ego_features(self.road, ego.speed, ego.lane, self._progress)
        decision = None
        if self.config.decision_features:
            route = self._route
            decision = decision_features(
                percept.scene, route.entry_point, route.to_ring - self._progress,
                route.to_entry - self._progress, ego.speed,
            )  # fmt: skip
        obs = self._encoder.encode(features, ego.xy, ego.heading, percept.scene, decision)
        e = states.index(EGO)
        rest = np.arange(len(states.ids)) != e
        xy, heading, speed = states.xy, states.heading, states.speed
        ttc = time_to_collision(
            xy[e], float(heading[e]), float(speed[e]), xy[rest], heading[rest], speed[rest]
        )
        info = {
            "is_success": bool(success),
            "collision": bool(collided),
            "rewards": dict(terms),
            "ego_speed": float(self._speed),
            "time": float(states.time),
            "route": tuple(int(a) for a in self._route.pair),
            "ttc": ttc,
            "ego": ego,
            "predictions": percept.scene,
        }
        if self.render_mode == "human":
            self.render()
        return obs, info

    @staticmethod
    def _front(s: VehicleStates) -> NDArray[np.float64]:
        """The ego's front bumper (world m): its centre plus half its length ahead."""
        e = s.index(EGO)
        h = float(s.heading[e])
        out: NDArray[np.float64] = s.xy[e] + 0.5 * float(s.length[e]) * np.array(
            [np.cos(h), np.sin(h)]
        )
        return out

    def _ego_state(self, s: VehicleStates) -> EgoState:
        e = s.index(EGO)
        route = self._route
        return EgoState(
            xy=s.xy[e].copy(),
            heading=float(s.heading[e]),
            speed=float(s.speed[e]),
            lane=s.lane[e],
            acceleration=float(self._accel),
            entry_point=route.entry_point.copy(),
            route_xy=route.xy.copy(),
            route_position=float(route.start + self._progress),
            ring_position=float(route.start + route.to_ring),
        )

    # gymnasium 1.2's Env.render returns an unbound TypeVar, which no override can match
    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override,unused-ignore]
        """Draw the last step (see :class:`~roundabout_env.envs.render.Renderer`).

        ``rgb_array`` returns an (H, W, 3) uint8 array; ``human`` draws into a matplotlib
        window (kept between calls, refreshed at ``render_fps``) and returns None; reset
        and step call it themselves in that mode, as Gymnasium prescribes. Where no window
        can be shown (no display, a non-interactive matplotlib backend) ``human`` warns
        once, when the env is made or at its first frame, and does not wait on frames:
        record ``rgb_array`` frames with ``gymnasium.wrappers.RecordVideo`` instead.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; use render_mode='rgb_array'")
            return None
        self._current  # noqa: B018 - with scenario="random": a clear error before reset()
        route = getattr(self, "_route", None)
        t = 0.0 if self._states is None else float(self._states.time) - self._t0
        return self._renderer.render(self._states, self._percept, route, t)
