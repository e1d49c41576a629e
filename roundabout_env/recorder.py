"""Record SUMO ground truth as the trajectory table of docs/conventions.md.

:func:`record` runs a scenario's traffic for a given time and returns every vehicle's
track with columns ``track_id,time,x,y,heading,speed,yaw_rate,lane_id,policy``:

- ``x, y``: the vehicle's centre, m; ``heading``: rad CCW from +x; ``speed``: SUMO's
  speed, m/s (see :mod:`roundabout_env.sumo_adapter`).
- ``yaw_rate``: rad/s, SUMO does not report it, so it is the central difference of
  the unwrapped heading over the neighbouring samples (one-sided at a track's ends).
- ``lane_id``: the lane of the vehicle's centre (the front bumper's lane, or the lane
  before it while the front is less than half a vehicle length into its lane), so that
  position and label refer to the same point; ``policy``: the ground-truth label of that
  lane from the net's topology (:class:`predictor.roadmap.RoadMap`): ``merge`` on
  a junction connection from an approach onto the ring or from the ring to an exit,
  ``lane_keep`` everywhere else.
- ``indicator`` (only with ``indicator=True``, ``roundabout record --indicator``): the
  turn indicator SUMO shows, ``none``, ``right`` or ``left``
  (:mod:`roundabout_env.sumo_adapter` reads it). SUMO signals a turn 7 s before its
  junction, so a ring car shows right all along the ring edge before its exit, and an
  approaching car shows right before it turns onto the ring. Off by default: the files of
  ``record`` keep the columns every consumer of them has read so far.

Track ids are integers in order of first appearance, so the same seed gives the same
table; rows are ordered by track, then time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from predictor.roadmap import RoadMap, load_sumo_net
from predictor.tracks import Tracks
from roundabout_env.scenarios import Scenario
from roundabout_env.sumo_adapter import Backend, SumoConfig, SumoSimulation


class RecordingError(ValueError):
    """A recording that cannot be made as asked (a bad duration); names the value."""


def record(
    scenario: Scenario,
    seconds: float,
    seed: int,
    *,
    density: str = "medium",
    step_length: float = 0.1,
    backend: Backend = "libsumo",
    road: RoadMap | None = None,
    front: bool = False,
    indicator: bool = False,
) -> Tracks:
    """Simulate ``seconds`` of traffic and return every vehicle's ground-truth track.

    Args:
        scenario: Net and routes.
        seconds: Simulated time, s (> 0).
        seed: Seeds the generator that seeds SUMO: same seed, same table.
        density: Traffic density name of the scenario's routes.
        step_length: SUMO step and sample period, s.
        backend: ``libsumo`` or ``traci``.
        road: The scenario's map, if already loaded (else loaded from the net).
        front: Also return SUMO's own reference point, the front bumper (what
            ``--fcd-output`` and ``traci.vehicle.getPosition`` give), as extra columns:
            ``length`` (m), ``front_x``, ``front_y`` (m: half a length ahead of the
            centre along the heading) and ``front_lane_id`` (the front bumper's lane).
        indicator: Also return the ``indicator`` column (SUMO's turn signals, the
            ground truth of :attr:`~predictor.tracks.Tracks.indicator`).

    Raises:
        RecordingError: ``seconds`` is not a positive number.
        UnknownScenarioError: the scenario has no routes of ``density``.
        SumoConfigError: a bad ``step_length`` or ``backend``, a missing net or routes file.
        SumoStartError: SUMO rejected the net or routes.
    """
    if not (isinstance(seconds, (int, float)) and np.isfinite(seconds) and seconds > 0):
        raise RecordingError(f"seconds must be a positive number, got {seconds!r}")
    road = road if road is not None else load_sumo_net(scenario.net_file)
    rng = np.random.default_rng(seed)
    sim = SumoSimulation(
        SumoConfig(scenario.net_file, (scenario.routes(density),), step_length, backend)
    )
    n_steps = round(seconds / step_length)
    chunks: list[_Chunk] = []
    track_of: dict[str, int] = {}
    front_lane: dict[str, str] = {}  # each vehicle's front lane at the last step
    behind: dict[str, str] = {}  # the lane its front was on before that one
    sim.start(rng=rng)
    try:
        for _ in range(n_steps):
            s = sim.step()
            if not s.ids:
                continue
            centre_lanes = []
            for i, vid in enumerate(s.ids):
                if vid not in track_of:
                    track_of[vid] = len(track_of)
                lane = s.lane[i]
                if front_lane.get(vid, lane) != lane:
                    behind[vid] = front_lane[vid]
                front_lane[vid] = lane
                # the centre is half a length behind the front: still on the lane before
                # while the front is less than that far into its lane
                centre_back = s.lane_position[i] < 0.5 * s.length[i] and vid in behind
                centre_lanes.append(behind[vid] if centre_back else lane)
            chunks.append(
                _Chunk(
                    np.array([track_of[v] for v in s.ids], dtype=np.int64),
                    np.full(len(s.ids), round(s.time / step_length)),
                    s.xy,
                    s.heading,
                    s.speed,
                    tuple(centre_lanes),
                    s.length,
                    s.lane,
                    s.indicator,
                )
            )
    finally:
        sim.close()
    return _assemble(chunks, road, step_length, front, indicator)


@dataclass(frozen=True)
class _Chunk:
    track: np.ndarray
    tick: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    lane: tuple[str, ...]
    length: np.ndarray
    front_lane: tuple[str, ...]
    indicator: np.ndarray


def _assemble(
    chunks: list[_Chunk], road: RoadMap, dt: float, front: bool, indicator: bool
) -> Tracks:
    if not chunks:
        empty = np.zeros(0)
        none = np.zeros(0, dtype=str)
        codes = np.zeros(0, dtype=np.int8) if indicator else None
        return Tracks(none, empty, empty, empty, empty, empty, empty, none, none, codes)
    track = np.concatenate([c.track for c in chunks])
    tick = np.concatenate([c.tick for c in chunks])
    xy = np.concatenate([c.xy for c in chunks])
    heading = np.concatenate([c.heading for c in chunks])
    speed = np.concatenate([c.speed for c in chunks])
    lane = np.array([ln for c in chunks for ln in c.lane], dtype=object)
    length = np.concatenate([np.asarray(c.length, dtype=np.float64) for c in chunks])
    front_lane = np.array([ln for c in chunks for ln in c.front_lane], dtype=object)
    signals = np.concatenate([c.indicator for c in chunks])
    order = np.lexsort((tick, track))
    track, tick, xy, heading, speed, lane, length, front_lane, signals = (
        track[order],
        tick[order],
        xy[order],
        heading[order],
        speed[order],
        lane[order],
        length[order],
        front_lane[order],
        signals[order],
    )
    yaw_rate = np.zeros(len(track))
    bounds = np.flatnonzero(np.diff(track)) + 1
    for idx in np.split(np.arange(len(track)), bounds):
        if len(idx) > 1:
            yaw_rate[idx] = np.gradient(np.unwrap(heading[idx]), tick[idx] * dt)
    policy_of = {lid: road.policy_of_lane(lid) for lid in set(lane.tolist())}
    policy = np.array([policy_of[lid] for lid in lane], dtype=object)
    return Tracks(
        track_id=np.array([str(t) for t in track], dtype=object),
        time=tick * dt,
        x=xy[:, 0].copy(),
        y=xy[:, 1].copy(),
        heading=heading,
        speed=speed,
        yaw_rate=yaw_rate,
        lane_id=lane,
        policy=policy,
        indicator=signals if indicator else None,
        extra=_front_columns(xy, heading, length, front_lane) if front else {},
    )


def _front_columns(
    xy: np.ndarray, heading: np.ndarray, length: np.ndarray, lane: np.ndarray
) -> dict[str, np.ndarray]:
    """The extra columns of ``record(front=True)``: the front bumper, as SUMO reports it."""
    half = 0.5 * length
    return {
        "length": length,
        "front_x": xy[:, 0] + half * np.cos(heading),
        "front_y": xy[:, 1] + half * np.sin(heading),
        "front_lane_id": lane.astype(str),
    }


def policy_sequence(policies: np.ndarray) -> list[str]:
    """Run-length compress a track's per-row policies: ``[lane_keep, merge, ...]``."""
    seq: list[str] = []
    for p in policies:
        if not seq or seq[-1] != p:
            seq.append(str(p))
    return seq


PASSAGE_SEQUENCE = ["lane_keep", "merge", "lane_keep", "merge", "lane_keep"]
"""The paper's eq. 43: approach, entry merge, ring, exit merge, exit."""


def complete_passages(tracks: Tracks, road: RoadMap, end_time: float | None = None) -> list[str]:
    """Track ids of the complete passages: in by an approach, out by an exit, off the net.

    A track counts when it drove an approach lane and, later, an exit lane, started
    before the ring (on the approach, or further out on an arm of several edges) and
    ended after it (on the exit or further out), before ``end_time`` (the recording's
    end: the vehicle left the net).
    """
    if tracks.lane_id is None:
        raise ValueError("complete_passages needs the lane_id column")
    end = float(np.max(tracks.time)) if end_time is None else end_time
    inside = {"ring", "entry_connection", "exit_connection", "ring_connection"}
    out = []
    for tid, idx in tracks.groups():
        if tracks.time[idx[-1]] >= end - 1e-9:
            continue
        kinds = [road.lane(str(lane)).kind for lane in tracks.lane_id[idx]]
        if kinds[0] in inside or kinds[-1] in inside or "approach" not in kinds:
            continue
        if "exit" in kinds[kinds.index("approach") :]:
            out.append(tid)
    return out
