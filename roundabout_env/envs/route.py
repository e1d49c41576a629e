"""The ego's route: its lanes, lengths, centreline, the exits it passes and its entry."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from predictor.roadmap import RoadMap

FloatArray = NDArray[np.float64]
#: Lane kinds that count as "on the ring" for ego feature 3.
RING_KINDS = ("ring", "ring_connection", "entry_connection")


def route_lanes(road: RoadMap, edges: tuple[str, ...]) -> list[str]:
    """The lanes of a route of ``edges`` in order: approach, junction lanes, ring, ..., exit."""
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
        edges: SUMO edges of the route.
        lanes: Its lanes in order (:func:`route_lanes`).
        start: Where the ego starts on its approach lane, m from the lane's start.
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

        The ego starts at the approach's start if the approach is shorter.
        """
        chain = route_lanes(road, edges)
        lanes = road.lanes
        start = max(0.0, lanes[chain[0]].length - ego_start)
        return cls(
            pair=pair,
            edges=tuple(edges),
            lanes=tuple(chain),
            start=start,
            to_ring=lanes[chain[0]].length - start,
            to_exit=sum(lanes[v].length for v in chain[:-1]) - start,
            exit_marks=exits_on_route(road, chain) - start,
            entry_point=entry_point(road, chain[0]),
            xy=route_polyline(road, chain),
        )

    def exits_left(self, progress: float) -> float:
        """Exits still to pass before its own after ``progress`` m: those whose branch is ahead."""
        return float(np.count_nonzero(self.exit_marks > progress))

    def ego_features(self, road: RoadMap, speed: float, lane: str, progress: float) -> FloatArray:
        """Observation features 0-4 of an ego at ``speed`` m/s on ``lane``, ``progress`` m on."""
        known = road.lanes.get(lane)
        on_ring = float(known is not None and known.kind in RING_KINDS)
        return np.array([speed, self.to_ring - progress, self.to_exit - progress,
                         on_ring, self.exits_left(progress)], dtype=np.float64)  # fmt: skip
