"""Benchmark: CHAMP time per update for tracks of 10 s, 60 s and 600 s (10 Hz).

The cost of one online update must not grow with the track's length (candidate change
points are pruned, policies are scored incrementally). Each track circles the paper
scenario's ring at 7 m/s, past every exit, so both policies stay in play (lane keep on the
ring, merge at each exit connection within reach); the time per update is measured over
the whole track and over its last 10 s, side by side in one run, and the ratio of the
600 s track to the 10 s track is printed. Usage::

    python scripts/bench_champ.py
"""

from __future__ import annotations

import math
import time

import numpy as np

from predictor.champ import OnlineChamp
from predictor.policies import PolicyLibrary
from predictor.roadmap import load_sumo_net
from roundabout_env.scenarios import get_scenario

DT = 0.1


def ring_track(road, seconds: float) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    """Positions and headings of a car circling the ring lane counter-clockwise."""
    r = road.ring_lane_radii[0]
    n = round(seconds / DT)
    a = 7.0 / r * DT * np.arange(n)
    xy = road.centre + r * np.column_stack([np.cos(a), np.sin(a)])
    return xy, a + math.pi / 2


def time_track(road, seconds: float) -> tuple[float, float, int]:  # type: ignore[no-untyped-def]
    xy, heading = ring_track(road, seconds)
    champ = OnlineChamp(PolicyLibrary(road), DT)
    stamps = np.empty(len(xy) + 1)
    stamps[0] = time.perf_counter()
    for i in range(len(xy)):
        champ.update(xy[i], float(heading[i]), 7.0)
        stamps[i + 1] = time.perf_counter()
    per = np.diff(stamps)
    last = per[-round(10.0 / DT) :]
    return float(per.mean()) * 1e6, float(np.median(last)) * 1e6, champ.particles


def main() -> None:
    road = load_sumo_net(get_scenario("paper").net_file)
    time_track(road, 5.0)  # warm up caches
    print(
        f"{'track':>8s} {'us/update (all)':>16s} {'us/update (last 10 s, median)':>30s}"
        f" {'particles':>10s}"
    )
    results = {}
    for seconds in (10.0, 60.0, 600.0):
        mean_us, last_us, particles = time_track(road, seconds)
        results[seconds] = last_us
        print(f"{seconds:7.0f}s {mean_us:16.0f} {last_us:30.0f} {particles:10d}")
    ratio = results[600.0] / results[10.0]
    verdict = "MET" if ratio <= 1.5 else "NOT MET"
    print(f"per-update time at 600 s / at 10 s: {ratio:.2f}x (target <= 1.5x: {verdict})")


if __name__ == "__main__":
    main()
