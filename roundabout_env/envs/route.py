"""The ego's route: its lanes, lengths, centreline, the exits it passes and its entry."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from predictor.roadmap import RoadMap

FloatArray = NDArray[np.float64]
#: Lane kinds that count as "on the ring" for ego feature 3.
RING_KINDS = ("ring", "ring_connection", "entry_connection")


def route_lanes(road: RoadMap, edges: tuple[str, ...]) -> list[str]:
    """The lanes of a route of ``edges`` in order: approach, junction lanes, ring, ..., exit.

    It keeps to the rightmost lane that leads on: from each lane, the lowest-index lane
    of the next edge it connects to. Where no lane of the chain so far connects on (a
    left-turn lane of a multi-lane approach, a bus lane), the previous edge's lane is
    swapped for the rightmost one that does.
    """
    by_edge: dict[str, list[str]] = {}
    for lane in road.lanes.values():
        by_edge.setdefault(lane.edge, []).append(lane.id)
    for ids in by_edge.values():
        ids.sort(key=lambda lid: road.lanes[lid].index)
    conns: dict[tuple[str, str], list[tuple[int, str, tuple[str, ...]]]] = {}
    for c in road.connections:
        if c.from_lane in road.lanes and c.to_lane in road.lanes:
            to = road.lanes[c.to_lane]
            conns.setdefault((c.from_lane, to.edge), []).append((to.index, c.to_lane, c.via))
    first = by_edge.get(edges[0])
    if not first:
        raise RuntimeError(f"route edge {edges[0]!r} is not in the map")
    chain = [first[0]]
    for edge in edges[1:]:
        found = sorted(conns.get((chain[-1], edge), []))
        if not found:
            for lid in by_edge.get(road.lanes[chain[-1]].edge, []):
                found = sorted(conns.get((lid, edge), []))
                if found:
                    chain[-1] = lid
                    break
        if found:
            _, to_lane, via = found[0]
            chain += [v for v in via if v in road.lanes]
            chain.append(to_lane)
        elif by_edge.get(edge):
            chain.append(by_edge[edge][0])
        else:
            raise RuntimeError(f"route edge {edge!r} is not in the map")
    return chain


def approach_index(road: RoadMap, chain: list[str]) -> int:
    """Index in ``chain`` of the approach lane: the last lane before the entry onto the ring."""
    for i, lane_id in enumerate(chain):
        if road.lanes[lane_id].kind == "entry_connection" or road.lanes[lane_id].kind == "ring":
            return max(0, i - 1)
    raise RuntimeError(f"the route {chain[0]} ... {chain[-1]} never enters the ring")


def distance_to_ring(road: RoadMap, edges: tuple[str, ...]) -> float:
    """Length of a route from its first edge's start to the yield line, m."""
    chain = route_lanes(road, edges)
    return sum(road.lanes[v].length for v in chain[: approach_index(road, chain) + 1])


def start_edges(road: RoadMap, edges: tuple[str, ...], ego_start: float) -> tuple[str, ...]:
    """The tail of ``edges`` from the edge on which a car ``ego_start`` m before the ring is.

    So on an approach made of several edges (an arm split by a junction further out) the
    ego starts on the right one; where that point is inside a junction, on the edge
    after it (a little nearer the ring); on an approach shorter than ``ego_start``, on the
    first edge.
    """
    chain = route_lanes(road, edges)
    k = approach_index(road, chain)
    ring_at = sum(road.lanes[v].length for v in chain[: k + 1])
    target = ring_at - ego_start
    starts: list[tuple[int, float, float]] = []  # (index in edges, start, length) before the ring
    pos = 0.0
    for lane_id in chain[: k + 1]:
        lane = road.lanes[lane_id]
        if lane.edge in edges:
            starts.append((edges.index(lane.edge), pos, lane.length))
        pos += lane.length
    chosen = 0
    for j, (i, start, length) in enumerate(starts):
        if start <= target + 1e-9:
            chosen = i
            if target > start + length and j + 1 < len(starts):
                chosen = starts[j + 1][0]
    return edges[chosen:]


def exits_on_route(road: RoadMap, chain: list[str]) -> FloatArray:
    """Where the route passes each exit it does not take (m from its approach lane's start).

    That is the start of each stretch of ring junction lanes, where the exit branches off.
    """
    marks, pos, prev = [], 0.0, ""
    for lane_id in chain:
        kind = road.lanes[lane_id].kind
        if kind == "ring_connection" and prev != "ring_connection":
            marks.append(pos)
        pos += road.lanes[lane_id].length
        prev = kind
    return np.array(marks, dtype=np.float64)


def route_polyline(road: RoadMap, chain: list[str]) -> FloatArray:
    """Centreline of the route (world m), from the start of its approach lane."""
    pts = np.vstack([road.lanes[v].shape for v in chain]).astype(np.float64)
    keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])
    out: FloatArray = pts[keep]
    return out


def entry_point(road: RoadMap, approach: str) -> FloatArray:
    """Where the entry from lane ``approach`` joins the ring (world m)."""
    for c in road.connections:
        if c.from_lane == approach and c.kind == "entry_connection" and c.via:
            end: FloatArray = road.lanes[c.via[-1]].shape[-1].copy()
            return end
    raise RuntimeError(f"lane {approach!r} has no entry onto the ring")


@dataclass(frozen=True)
class EgoRoute:
    """One episode's ego route; distances in m, ``start`` along the approach lane.

    Attributes:
        pair: (entry arm, exit arm).
        edges: SUMO edges of the route, from the edge the ego starts on.
        lanes: Its lanes in order (:func:`route_lanes`).
        start: Where the ego starts on its first edge, m from the lane's start.
        to_ring: Route distance from the start to the yield line (end of the approach), m.
        to_exit: Route distance from the start to the start of its exit lane, m.
        exit_marks: Route distances from the start to each exit it passes, m.
        entry_point: (2,) where its entry joins the ring, m.
        xy: (M, 2) centreline from the start of the approach lane, m.
    """

    pair: tuple[int, int]
    edges: tuple[str, ...]
    lanes: tuple[str, ...]
    start: float
    to_ring: float
    to_exit: float
    exit_marks: FloatArray
    entry_point: FloatArray
    xy: FloatArray

    @classmethod
    def build(
        cls, road: RoadMap, pair: tuple[int, int], edges: tuple[str, ...], ego_start: float
    ) -> EgoRoute:
        """The route of ``edges`` with the ego ``ego_start`` m before the ring.

        The route is cut to start on the edge of the ego's start (:func:`start_edges`);
        the ego starts at the approach's start if the approach is shorter.
        """
        edges = start_edges(road, tuple(edges), ego_start)
        chain = route_lanes(road, edges)
        lanes = road.lanes
        k = approach_index(road, chain)
        ring_at = sum(lanes[v].length for v in chain[: k + 1])
        start = float(np.clip(ring_at - ego_start, 0.0, lanes[chain[0]].length))
        return cls(
            pair=pair,
            edges=edges,
            lanes=tuple(chain),
            start=start,
            to_ring=ring_at - start,
            to_exit=sum(lanes[v].length for v in chain[:-1]) - start,
            exit_marks=exits_on_route(road, chain) - start,
            entry_point=entry_point(road, chain[k]),
            xy=route_polyline(road, chain),
        )

    def progress_of(self, front: FloatArray, near: float, window: float = 30.0) -> float:
        """Route distance from the start (m) of the point on the centreline nearest ``front``.

        ``front`` is the ego's front bumper (world m; SUMO's lane position is the front
        bumper's too, so ``start`` is where that point began); only the centreline within
        ``window`` m of the progress ``near`` is searched, so a route that passes close
        to itself cannot make the ego jump. This is the ego's progress, rather than its
        speed integrated over time: SUMO's lane lengths differ from their drawn shapes'
        (on junctions, and on nets whose edges carry a length attribute), and on a net of
        many short ring edges the integral drifted 6 m from the ego's place in one
        passage, which put the car ahead nearer than the ego believed.
        """
        arc = self._arc()
        lo = max(0, int(np.searchsorted(arc, self.start + near - window, side="right")) - 1)
        hi = min(len(arc) - 1, int(np.searchsorted(arc, self.start + near + window)) + 1)
        a, b = self.xy[lo:hi], self.xy[lo + 1 : hi + 1]
        seg = b - a
        length2 = np.maximum(np.einsum("ij,ij->i", seg, seg), 1e-12)
        t = np.clip(np.einsum("ij,ij->i", front - a, seg) / length2, 0.0, 1.0)
        foot = a + t[:, None] * seg
        k = int(np.argmin(np.hypot(*(foot - front).T)))
        return float(arc[lo + k] + t[k] * math.sqrt(length2[k]) - self.start)

    def _arc(self) -> FloatArray:
        """Arc length of each centreline point from the start of the approach lane, m."""
        cached = self.__dict__.get("_arc_cache")
        if cached is None:
            steps = np.hypot(*np.diff(self.xy, axis=0).T)
            cached = np.concatenate([[0.0], np.cumsum(steps)])
            object.__setattr__(self, "_arc_cache", cached)
        out: FloatArray = cached
        return out

    @property
    def to_entry(self) -> float:
        """Route distance from the start to the point nearest ``entry_point``, m."""
        cached = self.__dict__.get("_entry_cache")
        if cached is None:
            cached = self.progress_of(self.entry_point, 0.0, window=math.inf)
            object.__setattr__(self, "_entry_cache", cached)
        return float(cached)

    def exits_left(self, progress: float) -> float:
        """Exits still to pass before its own after ``progress`` m: those whose branch is ahead."""
        return float(np.count_nonzero(self.exit_marks > progress))

    def ego_features(self, road: RoadMap, speed: float, lane: str, progress: float) -> FloatArray:
        """Observation features 0-4 of an ego at ``speed`` m/s on ``lane``, ``progress`` m on."""
        known = road.lanes.get(lane)
        on_ring = float(known is not None and known.kind in RING_KINDS)
        return np.array([speed, self.to_ring - progress, self.to_exit - progress,
                         on_ring, self.exits_left(progress)], dtype=np.float64)  # fmt: skip
