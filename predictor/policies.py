"""The paper's two policies (eq. 42), lane keep and merge, as closed-loop simulations.

A policy, started from a car's state at the beginning of a segment, is a reference path on
the map and a controller: the CTRV model (eqs. 7-8) driven by pure pursuit along the path,
at the speed the car was observed to drive (so only the path, not the speed profile,
distinguishes the policies). The simulated trajectory is compared with the observations
(eqs. 44-45: independent Gaussians on x, y and heading), with one fitted continuous
parameter, the car's constant lateral offset from the path (its maximum likelihood value
is the mean lateral residual, so it is fitted incrementally with running sums). BIC
(eq. 35) counts ``k = 1`` for lane keep and ``k = 2`` for merge, whose connection is a
second, discrete choice; that extra half log n is also what breaks the ties of a standing
or barely moving car in favour of lane keep.

Reference paths, from the lane matched at the segment start (nearest centreline within
``max_angle`` of the heading), for any roundabout map:

=====================  ===========================================  ============================
car on                 lane keep                                    merge
=====================  ===========================================  ============================
approach, exit, other  the lane, then straight on                   approach: its entry
                                                                    connection; else none
ring lane              the ring lanes ahead (the circle)            the next exit connection
entry/exit connection  straight on along the connection's direction  the rest of the connection
                       at the car
=====================  ===========================================  ============================

A merge path is the junction connection alone: a car that is still before it is pulled
into the turn at once, and once past its end the simulated car stops there, so a merge
explains the data only while the car is actually turning through the connection, and lane
keep explains the straight and circular stretches. This keeps the two policies from tying
on any stretch of road, which would let change points drift.

Controller (chosen, not given by the paper): pure pursuit with a lookahead of
``clip(v * lookahead_time, lookahead_min, lookahead_max)`` metres and the yaw rate limited
to ``max_yaw_rate``. Lookahead 0.6 s (4-10 m) follows the shipped scenarios' junction
curves (radius about 8-12 m) with under 0.2 m of cross-track error.
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from predictor.roadmap import Lane, RoadMap
from predictor.validation import require_positive

FloatArray = NDArray[np.float64]

POLICY_NAMES: tuple[str, ...] = ("lane_keep", "merge")
RING_KINDS = frozenset({"ring", "ring_connection"})


class PolicyError(ValueError):
    """A policy name or policy input that does not exist or cannot be used."""


def check_policy(name: str) -> str:
    """Return ``name`` if it is a known policy; PolicyError otherwise."""
    if name not in POLICY_NAMES:
        raise PolicyError(f"unknown policy {name!r}; known: {', '.join(POLICY_NAMES)}")
    return name


@dataclass(frozen=True)
class PolicyParams:
    """Controller and residual model of the policies.

    Attributes:
        xy_std: Std of the x and y residuals around a simulated trajectory, m.
        heading_std: Std of the heading residual, rad.
        lookahead_time: Pure-pursuit lookahead, s of travel.
        lookahead_min: Shortest lookahead, m.
        lookahead_max: Longest lookahead, m.
        max_yaw_rate: Largest yaw rate the controller commands, rad/s.
        max_angle: Largest heading difference to a lane that can be matched, rad.
        horizon: Length of the lane-keep reference paths, m.
        merge_reach: A merge can start only this close (m, along the lane) to the start
            of its connection: a car further away is not merging yet, and a merge path
            seen from far away runs almost straight along the lane, so it would tie with
            lane keep and let merge segments start early (measured: queued cars got merges
            starting up to 10 s before the junction).
    """

    xy_std: float = 0.3
    heading_std: float = 0.15
    lookahead_time: float = 0.6
    lookahead_min: float = 4.0
    lookahead_max: float = 10.0
    max_yaw_rate: float = 2.0
    max_angle: float = 1.0
    horizon: float = 120.0
    merge_reach: float = 2.0

    def __post_init__(self) -> None:
        require_positive(self, "xy_std", "heading_std", "lookahead_time", "lookahead_min",
                         "lookahead_max", "max_yaw_rate", "max_angle", "horizon",
                         "merge_reach")  # fmt: skip


@dataclass
class Path:
    """A reference polyline with cumulative arc length.

    Attributes:
        points: (M, 2) m.
        s: (M,) arc length at each point, m.
        stop_at_end: The simulated car stops at the end (merge paths).
    """

    points: FloatArray
    s: FloatArray
    stop_at_end: bool = False

    @classmethod
    def from_points(cls, points: FloatArray, stop_at_end: bool = False) -> Path:
        """A path through ``points`` (duplicates removed)."""
        pts = np.asarray(points, dtype=np.float64)
        keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])
        pts = pts[keep]
        if len(pts) < 2:
            raise PolicyError("a reference path needs two distinct points")
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        return cls(pts, s, stop_at_end)

    def __post_init__(self) -> None:
        self.length = float(self.s[-1])  #: Total length, m.
        # plain Python copies: a step touches a few points, where numpy's call overhead
        # would cost more than the arithmetic
        self._pts: list[tuple[float, float]] = [(float(a), float(b)) for a, b in self.points]
        self._s: list[float] = [float(v) for v in self.s]

    def point_at(self, s: float) -> tuple[float, float]:
        """Point ``(x, y)`` at arc length ``s`` (clamped to the path), m."""
        s = min(max(s, 0.0), self.length)
        i = bisect.bisect_right(self._s, s) - 1
        i = min(max(i, 0), len(self._s) - 2)
        f = (s - self._s[i]) / max(self._s[i + 1] - self._s[i], 1e-12)
        (ax, ay), (bx, by) = self._pts[i], self._pts[i + 1]
        return ax + f * (bx - ax), ay + f * (by - ay)

    def project(self, x: float, y: float, start: int = 0, window: int = 6) -> tuple[float, int]:
        """Arc length of the foot point of ``(x, y)`` searched from segment ``start`` onward.

        Only ``window`` segments from ``start`` are searched (the simulated car moves
        forward), so a step costs O(1). Returns the arc length and the segment index.
        """
        pts, cum = self._pts, self._s
        last = len(pts) - 2
        i0 = min(start, last)
        best_d, best_s, best_i = math.inf, 0.0, i0
        for i in range(i0, min(i0 + window, last + 1)):
            (ax, ay), (bx, by) = pts[i], pts[i + 1]
            dx, dy = bx - ax, by - ay
            l2 = dx * dx + dy * dy
            t = ((x - ax) * dx + (y - ay) * dy) / l2 if l2 > 1e-12 else 0.0
            t = min(max(t, 0.0), 1.0)
            fx, fy = ax + t * dx - x, ay + t * dy - y
            d = fx * fx + fy * fy
            if d < best_d:
                best_d, best_s, best_i = d, cum[i] + t * math.sqrt(l2), i
        return best_s, best_i


def _wrap(angle: float) -> float:
    """Wrap one angle (rad) to (-pi, pi]."""
    out = math.remainder(angle, 2.0 * math.pi)
    return math.pi if out == -math.pi else out


def _straight(origin: FloatArray, heading: float, length: float) -> FloatArray:
    return np.array([origin, origin + length * np.array([math.cos(heading), math.sin(heading)])])


def _lane_from(lane: Lane, s: float) -> FloatArray:
    """The lane's centreline from arc length ``s`` on."""
    seg = np.hypot(*np.diff(lane.shape, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1))
    f = (s - cum[i]) / max(seg[i], 1e-12)
    start = lane.shape[i] + min(max(f, 0.0), 1.0) * (lane.shape[i + 1] - lane.shape[i])
    return np.vstack([start, lane.shape[i + 1 :]])


class PolicyLibrary:
    """Reference paths of the policies on one road map.

    Args:
        road: The roundabout.
        params: Controller and residual model.
    """

    def __init__(self, road: RoadMap, params: PolicyParams | None = None) -> None:
        self.road = road
        self.params = params or PolicyParams()
        self._next: dict[str, list[tuple[str, str, tuple[str, ...]]]] = {}
        for c in road.connections:
            self._next.setdefault(c.from_lane, []).append((c.kind, c.to_lane, c.via))
        # the normal lane each junction lane belongs to as "from", for cars matched on it
        self._via_next: dict[str, str] = {}
        for c in road.connections:
            chain = [*c.via, c.to_lane]
            for a, b in itertools.pairwise(chain):
                self._via_next[a] = b

    def match(self, xy: FloatArray, heading: float) -> tuple[Lane, float]:
        """The lane a car at ``xy`` with ``heading`` is on, and its arc position on it (m)."""
        ids, _, along = self.road.nearest_lane(
            np.asarray(xy, dtype=np.float64)[None], np.array([heading]), self.params.max_angle
        )
        return self.road.lane(ids[0]), float(along[0])

    def paths(self, xy: FloatArray, heading: float) -> dict[str, Path | None]:
        """Reference path of each policy for a car at ``xy`` (m) with ``heading`` (rad)."""
        lane, s = self.match(xy, heading)
        horizon = self.params.horizon
        out: dict[str, Path | None] = {"lane_keep": None, "merge": None}
        if lane.kind in ("entry_connection", "exit_connection"):
            rest = _lane_from(lane, min(s, lane.length - 0.5))
            pts = rest
            cur = lane.id
            while cur in self._via_next and self.road.lane(cur).kind == lane.kind:
                cur = self._via_next[cur]
                if self.road.lane(cur).kind != lane.kind:
                    break
                pts = np.vstack([pts, self.road.lane(cur).shape[1:]])
            out["merge"] = Path.from_points(pts, stop_at_end=True)
            d = rest[1] - rest[0]
            out["lane_keep"] = Path.from_points(_straight(rest[0], math.atan2(d[1], d[0]), horizon))
            return out
        if lane.kind in RING_KINDS:
            pts = _lane_from(lane, s)
            total = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
            cur = lane.id
            exit_path: FloatArray | None = None
            guard = 0
            while total < horizon and guard < 64:
                guard += 1
                nxt = self._ring_successor(cur)
                if exit_path is None and total <= self.params.merge_reach:
                    exit_path = self._exit_from(cur)
                if nxt is None:
                    break
                shape = self.road.lane(nxt).shape
                pts = np.vstack([pts, shape[1:]])
                total += float(np.sum(np.hypot(*np.diff(shape, axis=0).T)))
                cur = nxt
            out["lane_keep"] = Path.from_points(pts)
            if exit_path is not None:
                out["merge"] = Path.from_points(exit_path, stop_at_end=True)
            return out
        # approach, exit, other: along the lane, then straight on
        rest = _lane_from(lane, s)
        d = rest[-1] - rest[-2]
        tail = _straight(rest[-1], math.atan2(d[1], d[0]), horizon)
        out["lane_keep"] = Path.from_points(np.vstack([rest, tail[1:]]))
        if lane.kind == "approach" and lane.length - s <= self.params.merge_reach:
            for kind, _, via in self._next.get(lane.id, []):
                if kind == "entry_connection" and via:
                    pts = np.vstack([self.road.lane(v).shape for v in via])
                    out["merge"] = Path.from_points(pts, stop_at_end=True)
                    break
        return out

    def _ring_successor(self, lane_id: str) -> str | None:
        lane = self.road.lane(lane_id)
        if lane.kind == "ring_connection":
            nxt = self._via_next.get(lane_id)
            return nxt if nxt is not None and self.road.lane(nxt).kind in RING_KINDS else None
        for kind, to_lane, via in self._next.get(lane_id, []):
            if kind == "ring_connection":
                return via[0] if via else to_lane
        return None

    def _exit_from(self, lane_id: str) -> FloatArray | None:
        for kind, _, via in self._next.get(lane_id, []):
            if kind == "exit_connection" and via:
                return np.vstack([self.road.lane(v).shape for v in via])
        return None


@dataclass
class PolicyFit:
    """One policy simulated from a segment start, with running residual sums.

    Feed observations with :meth:`add`; :meth:`log_likelihood` is the maximised
    log-likelihood of eqs. 44-45 over the segment so far (lateral offset fitted).
    """

    path: Path
    params: PolicyParams
    x: float
    y: float
    theta: float
    cursor: int = 0
    n: int = 0
    sum_e2: float = 0.0
    sum_en: float = 0.0
    sum_h2: float = 0.0
    stopped: bool = field(default=False)

    def add(self, xy: FloatArray, heading: float, speed: float, dt: float) -> None:
        """Advance the simulation by ``dt`` at ``speed`` and score the observation."""
        if self.n > 0:
            self._advance(speed, dt)
        ex, ey = float(xy[0]) - self.x, float(xy[1]) - self.y
        nx, ny = -math.sin(self.theta), math.cos(self.theta)
        self.n += 1
        self.sum_e2 += ex * ex + ey * ey
        self.sum_en += ex * nx + ey * ny
        eh = _wrap(heading - self.theta)
        self.sum_h2 += eh * eh

    def _advance(self, speed: float, dt: float) -> None:
        prm = self.params
        s_here, self.cursor = self.path.project(self.x, self.y, self.cursor)
        if self.path.stop_at_end and s_here >= self.path.length - 1e-6:
            self.stopped = True
        if self.stopped:
            return
        look = min(max(speed * prm.lookahead_time, prm.lookahead_min), prm.lookahead_max)
        target = self.path.point_at(s_here + look)
        if self.path.stop_at_end and s_here + look > self.path.length:
            # aim along the end tangent so the car does not cut the last metres
            extra = s_here + look - self.path.length
            (ax, ay), (bx, by) = self.path._pts[-2], self.path._pts[-1]
            norm = max(math.hypot(bx - ax, by - ay), 1e-12)
            target = (bx + extra * (bx - ax) / norm, by + extra * (by - ay) / norm)
        alpha = math.atan2(target[1] - self.y, target[0] - self.x) - self.theta
        omega = 2.0 * speed * math.sin(alpha) / look
        omega = min(max(omega, -prm.max_yaw_rate), prm.max_yaw_rate)
        half = 0.5 * omega * dt
        dist = speed * dt * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
        self.x += dist * math.cos(self.theta + half)
        self.y += dist * math.sin(self.theta + half)
        self.theta = _wrap(self.theta + omega * dt)

    def log_likelihood(self) -> float:
        """Max log p(o | policy, offset) of the samples so far (eqs. 44-45)."""
        if self.n == 0:
            return 0.0
        prm = self.params
        offset = self.sum_en / self.n
        sse = max(self.sum_e2 - self.n * offset * offset, 0.0)
        var_xy, var_h = prm.xy_std**2, prm.heading_std**2
        return (
            -0.5 * sse / var_xy
            - 0.5 * self.sum_h2 / var_h
            - self.n * (math.log(2 * math.pi * var_xy) + 0.5 * math.log(2 * math.pi * var_h))
        )


#: Residual model for tracker estimates (filtered or smoothed) rather than clean tracks:
#: their errors (0.2-0.35 m, 0.05-0.1 rad) add to the policies' own residuals. Chosen on
#: the paper scenario with ``scripts/evaluate_champ.py``.
ESTIMATE_RESIDUALS = PolicyParams(xy_std=0.45, heading_std=0.25)

#: Residual model for raw noisy measurements (the paper's eq. 14 noise added).
RAW_RESIDUALS = PolicyParams(xy_std=0.6, heading_std=0.55)

#: Parameters fitted per segment for each policy (BIC penalty of eq. 35): the lateral offset.
POLICY_K: dict[str, int] = {"lane_keep": 1, "merge": 2}
