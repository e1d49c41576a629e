"""Scripted ego policies for ``Roundabout-v0``, using only the environment's public API.

Each agent reads the observation and ``info`` (``info["ego"]``, an
:class:`~roundabout_env.scene.EgoState`, and ``info["predictions"]``, a
:class:`~roundabout_env.scene.Scene`) and returns an action for the env's action space.
Nothing here knows the shipped scenarios: the geometry comes from the ego's own route
centreline and the positions of the other cars.

- :class:`GapAcceptanceAgent` (``scripted-predictive``): at the yield line it enters when
  no forecast hypothesis of meaningful probability (``min_probability``) puts another car
  on its path near the time the ego is there; in ``predicted`` mode those hypotheses are the
  forecaster's route options (a car about to leave at the ego's arm does not block it).
- The same agent in ``measured`` mode (``scripted-cv``): the hypotheses are then one
  constant-velocity extrapolation of the noisy measurements per car.
- :class:`CautiousAgent` (``cautious``): stops at the yield line, and goes only when no car
  is within ``sector_radius`` of its entry point (other than cars behind it on its path).

All three follow the car ahead on their path (a Krauss-style safe speed) and keep to
``cruise_speed``. All go only after the way has been clear for ``confirm`` decisions in a
row: that makes them robust to a single step's wrong forecast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from roundabout_env.scene import EgoState, Scene

FloatArray = NDArray[np.float64]


class RoutePath:
    """The ego's route centreline, with projection of points onto it.

    Args:
        pts: (M, 2) polyline, m.
    """

    def __init__(self, pts: FloatArray) -> None:
        pts = np.asarray(pts, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError(f"a route needs an (M >= 2, 2) polyline, got shape {pts.shape}")
        self.a = pts[:-1]
        d = np.diff(pts, axis=0)
        self.seg_len = np.hypot(d[:, 0], d[:, 1])
        self.u = d / np.maximum(self.seg_len, 1e-12)[:, None]
        self.s0 = np.concatenate([[0.0], np.cumsum(self.seg_len)[:-1]])
        self.heading = np.arctan2(self.u[:, 1], self.u[:, 0])

    def project(self, xy: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Arc length (m), distance from the route (m) and route heading (rad) of each point.

        Args:
            xy: (..., 2) points, m.
        """
        p = np.asarray(xy, dtype=np.float64)
        shape = p.shape[:-1]
        p = p.reshape(-1, 2)
        rel = p[:, None, :] - self.a[None]  # (P, S, 2)
        t = np.clip(np.einsum("psk,sk->ps", rel, self.u), 0.0, self.seg_len)
        foot = self.a[None] + t[..., None] * self.u[None]
        dist = np.hypot(*(p[:, None, :] - foot).transpose(2, 0, 1))
        best = np.argmin(dist, axis=1)
        rows = np.arange(len(p))
        s = self.s0[best] + t[rows, best]
        return (
            s.reshape(shape),
            dist[rows, best].reshape(shape),
            self.heading[best].reshape(shape),
        )


@dataclass(frozen=True)
class DrivingParams:
    """What every scripted agent shares: speed keeping, car following, the yield line.

    Attributes:
        cruise_speed: Speed kept when nothing is in the way, m/s.
        comfort_decel: Deceleration planned for stopping at the yield line, m/s^2.
        stop_margin: Where to stop, before the yield line, m.
        path_width: A car this close to the route centreline is on the ego's path, m.
        follow_decel: Deceleration assumed available when following, m/s^2.
        follow_time: Reaction time of the car following, s.
        min_gap: Bumper gap kept to the car ahead when stopped, m.
        car_length: Centre to centre distance of two cars touching bumpers, m.
        aligned: A car heading within this of the route (rad) is going the ego's way.
        confirm: Decisions in a row the way must be clear before the ego goes.
        cut_in_time: A car that will be on the path this many seconds on, at its heading
            and speed, is followed already (a lane change into the ego's lane ahead).
        body_points: Points along a car's heading from its centre, m, checked for being
            on the path (its nose and a long vehicle's tail).
        slow_speed: Cars slower than this (m/s) are in the way on the path whatever their
            heading, and beside it on the ring (:meth:`ScriptedAgent._waiting_beside`).
        beside_width: The lane beside the path: from ``path_width`` to ``path_width``
            plus this from the centreline, m.
        beside_ahead: How far ahead a car waiting beside is watched, m.
        pass_speed: Speed the ego passes a car waiting beside at, m/s.
        let_in_patience: The longest the ego waits behind a car it lets in, s.
    """

    cruise_speed: float = 9.0
    comfort_decel: float = 2.5
    stop_margin: float = 1.0
    path_width: float = 2.2
    follow_decel: float = 4.0
    follow_time: float = 1.0
    min_gap: float = 2.5
    car_length: float = 5.0
    aligned: float = 1.0
    confirm: int = 2
    cut_in_time: float = 1.0
    body_points: tuple[float, ...] = (-4.0, -2.0, 2.0, 4.0)
    slow_speed: float = 3.0
    beside_width: float = 2.5
    beside_ahead: float = 25.0
    pass_speed: float = 4.0
    let_in_patience: float = 4.0


@dataclass(frozen=True)
class GapParams:
    """Gap acceptance (:class:`GapAcceptanceAgent`).

    Set by hand (a 1 s time gap, a car length and a margin of clearance) and checked with
    ``roundabout evaluate`` rather than searched. On ``Roundabout-v0`` (200 seeds) the
    ``predicted``-mode agent had 99.0% success and no collision. On
    ``RoundaboutThreeArm-v0`` (100 seeds) it had 100% and no collision, on
    ``RoundaboutTwoLane-v0`` (100 seeds) 99%, no collision and one timeout. The
    two-decision confirmation (``DrivingParams.confirm``) removed the two two-lane
    collisions, where a one-step forecast error had let the ego in.

    Attributes:
        min_probability: Hypotheses at least this probable are respected.
        go_accel: Acceleration the ego plans with when it enters, m/s^2.
        clear_ahead: A car on the ego's path this far ahead of the ego (m) at a forecast
            time is no conflict: the ego will follow it.
        clear_behind: Nor is one this far behind, m, plus ``time_gap`` of its speed.
        time_gap: Time gap left to a car that will come up behind the ego, s.
    """

    min_probability: float = 0.1
    go_accel: float = 2.0
    clear_ahead: float = 8.0
    clear_behind: float = 6.0
    time_gap: float = 1.0


class ScriptedAgent:
    """Speed keeping, car following and stopping at the yield line.

    Subclasses decide when to go (:meth:`may_enter`).

    Args:
        action_space: The environment's action space (``Discrete(4)`` or ``Box(1,)``).
        max_accel: The env's ``max_accel`` (m/s^2).
        max_decel: The env's ``max_decel`` (m/s^2).
        decision_period: The env's decision period, s.
        driving: Shared driving parameters.
    """

    name = "scripted"
    obs_mode = "truth"

    def __init__(
        self,
        action_space: spaces.Space[Any],
        max_accel: float = 2.5,
        max_decel: float = 6.0,
        decision_period: float = 0.5,
        driving: DrivingParams | None = None,
    ) -> None:
        if not isinstance(action_space, (spaces.Discrete, spaces.Box)):
            raise TypeError(f"scripted agents drive Discrete(4) or Box(1,), got {action_space}")
        self.action_space = action_space
        self.max_accel, self.max_decel = max_accel, max_decel
        self.dt = decision_period
        self.driving = driving or DrivingParams()
        self._route: RoutePath | None = None
        self._committed = False
        self._clear = 0  # decisions in a row that may_enter() said go
        self._letting_in: dict[str, int] = {}  # cars waiting beside it stops behind: decisions

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> ScriptedAgent:
        """An agent set up from a (possibly wrapped) ``RoundaboutEnv``'s config."""
        cfg = env.unwrapped.config
        return cls(env.action_space, cfg.max_accel, cfg.max_decel, cfg.decision_period, **kwargs)

    def reset(self) -> None:
        """Forget the previous episode."""
        self._route = None
        self._committed = False
        self._clear = 0
        self._letting_in = {}

    def act(self, obs: Any, info: dict[str, Any]) -> Any:
        """The action for this decision step."""
        ego: EgoState = info["ego"]
        scene: Scene = info["predictions"]
        if self._route is None:
            self._route = RoutePath(ego.route_xy)
        route = self._route
        s_ego = ego.route_position
        to_yield = ego.ring_position - s_ego
        target = min(self.driving.cruise_speed, self._follow_speed(route, ego, scene))
        if to_yield > 0.0 and not self._committed:
            # until it commits, the ego keeps to a speed from which it can stop at the line;
            # it commits to a "go" once it could no longer stop comfortably before the line
            # a "go" counts once it has held for `confirm` decisions in a row: one step's
            # forecast can be wrong (a ring car map-matched onto an exit for one step let
            # the ego in twice in 100 two-lane episodes)
            self._clear = self._clear + 1 if self.may_enter(route, ego, scene) else 0
            if self._clear >= self.driving.confirm:
                self._committed = to_yield < self.commit_distance(ego.speed)
            else:
                reach = max(0.0, to_yield - self.driving.stop_margin)
                target = min(target, math.sqrt(2.0 * self.driving.comfort_decel * reach))
        return self._action_for(target, ego.speed)

    # ------------------------------------------------------------------ to override
    def may_enter(self, route: RoutePath, ego: EgoState, scene: Scene) -> bool:
        """Whether the ego may go now; once True, it drives into the ring (committed)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ helpers
    def commit_distance(self, speed: float) -> float:
        """Nearer than this to the yield line (m), a decision to go is final."""
        prm = self.driving
        return speed * speed / (2.0 * prm.comfort_decel) + prm.stop_margin + speed * self.dt

    def _go_plan(self, ego: EgoState, times: FloatArray, accel: float) -> FloatArray:
        """Arc length of the ego at ``times`` if it speeds up at ``accel`` to cruise speed."""
        v0, vmax = ego.speed, self.driving.cruise_speed
        t_acc = max(0.0, (vmax - v0) / accel)
        t1 = np.minimum(times, t_acc)
        out: FloatArray = ego.route_position + v0 * t1 + 0.5 * accel * t1**2 + vmax * (times - t1)
        return out

    @staticmethod
    def _project(route: RoutePath, scene: Scene) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Each car's arc length and distance from the route, and its heading off the route's."""
        if not scene.ids:
            return np.zeros(0), np.zeros(0), np.zeros(0)
        s, d, h = route.project(scene.xy)
        dh = np.abs((scene.heading - h + math.pi) % (2 * math.pi) - math.pi)
        return s, d, dh

    def _others_on_path(
        self, route: RoutePath, ego: EgoState, scene: Scene
    ) -> tuple[NDArray[np.bool_], FloatArray]:
        """(on path and going the ego's way mask, their arc lengths) for the scene's cars."""
        s, d, dh = self._project(route, scene)
        return self._on_path(scene, d, dh), s

    def _on_path(self, scene: Scene, d: FloatArray, dh: FloatArray) -> NDArray[np.bool_]:
        """Cars on the path going the ego's way, from their distance and heading off it."""
        # a slow car on the path is in the way whatever its heading (at a standstill the
        # tracker's heading rests on the noisy heading measurement alone)
        way = (dh < self.driving.aligned) | (scene.speed < self.driving.slow_speed)
        on: NDArray[np.bool_] = (d < self.driving.path_width) & way
        return on

    def _cutting_in(
        self, route: RoutePath, ego: EgoState, scene: Scene
    ) -> tuple[NDArray[np.bool_], FloatArray]:
        """Cars whose body, or where their heading takes them, is on the ego's path.

        (mask, the smallest arc length of such a point per car.) A car changing lanes
        into the ego's, or merging in at an angle, is beside the path with its centre
        until the middle of the manoeuvre, while its nose, its tail (a long vehicle's) or
        its position ``cut_in_time`` on at its speed and heading already is on the path.
        The points: ``body_points`` along its heading around its centre, and that one.
        Measured on the six-arm two-lane ring of ``scripts/external_nets.py`` (ext6),
        where SUMO's ring cars change to the outer lane before their exit, often from a
        standstill, and trucks merge at an angle: following only cars with the centre on
        the path, 8 of 100 episodes ended in a collision.
        """
        prm = self.driving
        offsets = np.array([*prm.body_points, 0.0])
        along = np.broadcast_to(offsets, (len(scene.ids), len(offsets))).copy()
        along[:, -1] = prm.cut_in_time * scene.speed
        c, si = np.cos(scene.heading)[:, None], np.sin(scene.heading)[:, None]
        pts = np.stack([scene.xy[:, :1] + along * c, scene.xy[:, 1:] + along * si], axis=-1)
        s, d, h = route.project(pts)
        dh = np.abs((scene.heading[:, None] - h + math.pi) % (2 * math.pi) - math.pi)
        hit = (d < prm.path_width) & (dh < prm.aligned)
        first: FloatArray = np.where(hit, s, np.inf).min(axis=1)
        cut: NDArray[np.bool_] = np.asarray(hit.any(axis=1), dtype=bool)
        return cut, first

    def _waiting_beside(
        self, ego: EgoState, scene: Scene, s: FloatArray, d: FloatArray, dh: FloatArray
    ) -> NDArray[np.bool_]:
        """Slow cars in the lane beside the ego's on the ring, ahead: it lets them in.

        A car stopped or crawling in the next ring lane is often waiting for a gap to
        change into the ego's (SUMO's ring cars change to the outer lane before their
        exit), and it turns in from a standstill; the tracker, which holds cars to their
        lane's centre, shows the turn a second or more late. So on the ring the ego stops
        behind such a car while it is more than a car length ahead, and passes one it is
        already level with at no more than ``pass_speed`` (stopping level with it, each
        waited for the other). Only past the entry (:meth:`_follow_speed`). ``s``, ``d``,
        ``dh``: the cars' projection onto the route (:meth:`_project`).
        """
        prm = self.driving
        ahead = s - ego.route_position
        out: NDArray[np.bool_] = (
            (scene.speed < prm.slow_speed)
            & (d >= prm.path_width)
            & (d < prm.path_width + prm.beside_width)
            & (dh < prm.aligned / 2.0)
            & (ahead > 0.0)
            & (ahead < prm.beside_ahead)
        )
        return out

    def _follow_speed(self, route: RoutePath, ego: EgoState, scene: Scene) -> float:
        """Safe speed behind the nearest car ahead on the ego's path (Krauss).

        On the ring, past the point where the ego's entry joins it, cars
        :meth:`_cutting_in` count as on the path at their first point on it (its
        nose or tail, so half a car length nearer than a centre), and one beside the ego
        (its point on the path within a car length behind) as ahead at no gap. The speed
        is the lowest over the cars ahead; ``pass_speed`` caps it while a car waits
        beside (:meth:`_waiting_beside`).
        """
        s_proj, d, dh = self._project(route, scene)
        on, s = self._on_path(scene, d, dh), s_proj
        ahead = on & (s > ego.route_position)
        cap = math.inf
        cut = np.zeros(len(scene.ids), dtype=bool)
        # cut-ins and cars waiting beside are a matter of the ring, past the entry (on the
        # approach and through the entry, ring cars crossing ahead would look the same,
        # and the gap acceptance has dealt with those)
        if scene.ids and ego.route_position > float(route.project(ego.entry_point)[0]):
            cut, s_cut = self._cutting_in(route, ego, scene)
            cut &= ~on & (s_cut > ego.route_position - self.driving.car_length)
            ahead |= cut
            s = np.where(cut, np.maximum(s_cut, ego.route_position), s)
            beside = self._waiting_beside(ego, scene, s_proj, d, dh)
            # one still a car length ahead is let in: the ego stops behind it; one the
            # ego is already level with, it passes slowly (stopping level with it, each
            # would wait for the other)
            let_in = beside & (s - ego.route_position > self.driving.car_length + 1.0)
            # a car once let in stays let in while it waits beside (the ego creeping up
            # behind it must not turn into passing it), for ``let_in_patience`` s at most:
            # a queue of cars waiting beside can wait for the ego as it waits for them
            waited = {
                v: self._letting_in.get(v, 0) + 1
                for i, v in enumerate(scene.ids)
                if beside[i] and (let_in[i] or v in self._letting_in)
            }
            self._letting_in = waited
            limit = self.driving.let_in_patience / self.dt
            let_in = np.array([0 < waited.get(v, 0) <= limit for v in scene.ids], dtype=bool)
            ahead |= let_in
            if (beside & ~let_in).any():
                cap = self.driving.pass_speed
        if not ahead.any():
            return cap
        # the slowest of the safe speeds behind each car ahead (the nearest is not always
        # the one that binds: a car cutting in fast ahead of a slow one)
        prm = self.driving
        idx = np.flatnonzero(ahead)
        centre = np.where(cut[idx], prm.car_length / 2.0, prm.car_length)
        gap = np.maximum(s[idx] - ego.route_position - centre - prm.min_gap, 0.0)
        b, tau, v_lead = prm.follow_decel, prm.follow_time, np.maximum(scene.speed[idx], 0.0)
        safe = -b * tau + np.sqrt((b * tau) ** 2 + v_lead**2 + 2.0 * b * gap)
        return min(cap, max(0.0, float(safe.min())))

    def _action_for(self, target: float, speed: float) -> Any:
        want = (target - speed) / self.dt
        if isinstance(self.action_space, spaces.Discrete):
            options = (-self.max_decel, -self.max_decel / 2.0, 0.0, self.max_accel)
            if want >= self.max_accel:
                return 3
            if want >= 0.0:
                return 2 if want < 0.5 * self.max_accel else 3
            # braking: the gentlest option that slows at least as much as wanted
            fits = [i for i in (2, 1, 0) if options[i] <= want]
            return fits[0] if fits else 0
        a = want / self.max_accel if want >= 0 else want / self.max_decel
        return np.array([min(max(a, -1.0), 1.0)], dtype=np.float32)


class GapAcceptanceAgent(ScriptedAgent):
    """Enters when no forecast hypothesis puts a car on the ego's path near the ego.

    Until it commits the ego keeps to a speed from which it can stop at the yield line.
    For each car other than those behind it on its own path, each hypothesis of
    probability >=
    ``min_probability`` is projected onto the ego's route; at every forecast time where it
    lies on the path, the ego under the "go" plan must be more than ``clear_ahead`` behind
    it or ``clear_behind`` plus ``time_gap`` of the car's speed ahead of it. Cars ahead on
    the ego's path are checked too (a queue at the yield line keeps it waiting), and a car
    on the ring converging with the entry is, however aligned it looks near the merge.
    And a hypothesis of a car not on the ego's path that is still closing in on the entry
    point at the horizon must not reach it (at its closing speed, straight-line distance)
    before the ego, under the "go" plan, is one car length past it plus ``time_gap``.

    Args:
        action_space, max_accel, max_decel, decision_period, driving: As
            :class:`ScriptedAgent`.
        gap: Gap acceptance parameters.
    """

    name = "scripted-predictive"
    obs_mode = "predicted"

    def __init__(self, *args: Any, gap: GapParams | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.gap = gap or GapParams()

    def may_enter(self, route: RoutePath, ego: EgoState, scene: Scene) -> bool:
        """True unless a hypothesis conflicts with the "go" plan."""
        times = scene.times
        prm = self.gap
        s_go = self._go_plan(ego, times, prm.go_accel)
        if not scene.ids:
            return True
        on, s_now = self._others_on_path(route, ego, scene)
        behind = on & (s_now < ego.route_position)
        # when the ego would be in and out of the entry, for cars still coming after the
        # forecast horizon
        s_entry = float(route.project(ego.entry_point)[0])
        t_out = self._time_to_reach(ego, s_entry + self.driving.car_length, prm.go_accel)
        horizon = float(times[-1])
        for j, hyps in enumerate(scene.hypotheses):
            if behind[j]:
                continue
            for _, p, mean in hyps:
                if p < prm.min_probability:
                    continue
                s, d, _ = route.project(mean)
                hit = d < self.driving.path_width
                if hit.any():
                    ahead = s[hit] - s_go[hit]  # > 0: the car is ahead of the ego
                    gap_behind = prm.clear_behind + prm.time_gap * float(scene.speed[j])
                    if np.any((ahead < prm.clear_ahead) & (-ahead < gap_behind)):
                        return False
                if not on[j] and len(mean) >= 2:
                    # still closing in on the entry point at the horizon: when does it get
                    # there? (straight-line distance: never later than along its path)
                    d_end = float(np.hypot(*(mean[-1] - ego.entry_point)))
                    d_prev = float(np.hypot(*(mean[-2] - ego.entry_point)))
                    step = float(times[-1] - times[-2])
                    closing = (d_prev - d_end) / step
                    if closing > 0.5 and horizon + d_end / closing < t_out + prm.time_gap:
                        return False
        return True

    def _time_to_reach(self, ego: EgoState, s_target: float, accel: float) -> float:
        """When the "go" plan reaches arc length ``s_target``, s (0 if already past)."""
        dist = s_target - ego.route_position
        if dist <= 0.0:
            return 0.0
        v0, vmax = ego.speed, self.driving.cruise_speed
        t_acc = max(0.0, (vmax - v0) / accel)
        d_acc = v0 * t_acc + 0.5 * accel * t_acc**2
        if dist <= d_acc:
            return (-v0 + math.sqrt(v0 * v0 + 2.0 * accel * dist)) / accel
        return t_acc + (dist - d_acc) / vmax


class CautiousAgent(ScriptedAgent):
    """Stops at the yield line; enters only when its ring sector is empty.

    Args:
        action_space, max_accel, max_decel, decision_period, driving: As
            :class:`ScriptedAgent`.
        sector_radius: No other car may be this close to the ego's entry point, m (cars
            behind the ego on its own path excepted).
        stopped_speed: The ego counts as stopped below this speed, m/s.
    """

    name = "cautious"
    obs_mode = "measured"

    def __init__(
        self, *args: Any, sector_radius: float = 30.0, stopped_speed: float = 0.5, **kwargs: Any
    ) -> None:
        super().__init__(*args, **kwargs)
        self.sector_radius = sector_radius
        self.stopped_speed = stopped_speed
        self._stopped = False

    def reset(self) -> None:
        """Forget the previous episode."""
        super().reset()
        self._stopped = False

    def commit_distance(self, speed: float) -> float:
        """Committed once it has stopped and found the sector empty."""
        return math.inf if self._stopped else -math.inf

    def may_enter(self, route: RoutePath, ego: EgoState, scene: Scene) -> bool:
        """Stopped at the yield line, with no car near the entry point."""
        to_yield = ego.ring_position - ego.route_position
        if not self._stopped:
            near_line = to_yield < self.driving.stop_margin + 3.0
            self._stopped = near_line and ego.speed < self.stopped_speed
            if not self._stopped:
                return False
        if not scene.ids:
            return True
        on, s = self._others_on_path(route, ego, scene)
        behind = on & (s < ego.route_position)
        near = np.hypot(*(scene.xy - ego.entry_point).T) < self.sector_radius
        return not np.any(near & ~behind)


AGENTS: dict[str, type[ScriptedAgent]] = {
    GapAcceptanceAgent.name: GapAcceptanceAgent,
    "scripted-cv": GapAcceptanceAgent,
    CautiousAgent.name: CautiousAgent,
}

#: The observation mode each scripted agent is evaluated in by default.
DEFAULT_OBS_MODE = {
    "scripted-predictive": "predicted",
    "scripted-cv": "measured",
    "cautious": "measured",
}
