"""Benchmark: cost of one sensor frame of the prediction stack for 10, 50 and 200 cars.

Synthetic traffic on the paper scenario's map: N cars drive the roundabout's routes (every
origin-destination pair in turn) at 6-10 m/s along the lane centrelines, observed with
the paper's noise (0.5 m, 0.5 rad) at 10 Hz; a car that reaches the end of its route is
replaced by a new one on the next route, so tracks are born and end all the time, as in
real traffic. Each N runs 20 s of warm-up frames (births, CHAMP's particle sets filling
up), then blocks of timed frames through :meth:`PredictionStack.step` (tracker + CHAMP +
route context), split by part: the tracker's ``step`` and CHAMP's ``update`` are timed
around their calls, the rest is the stack's own work (lane match, context, births).
Times are the calling thread's CPU time (single-threaded work). The car counts take turns
in rounds, so a slow spell of a shared machine hits them alike, and each reports its best
block, as ``timeit`` does (interference only ever adds time; on this machine single runs
varied by 30%), with the median beside it.

The issue's targets: at 50 cars at most 20 µs per car per frame for tracker + CHAMP, and
the cost per car not rising with the number of cars. The numba kernels' first-call
compile time is measured in a fresh process with an empty cache (``NUMBA_CACHE_DIR`` set
to a new directory); later processes load the compiled code from the cache.

Usage::

    python scripts/bench_stack.py [--seconds 5] [--rounds 5] [--cars 10 50 200]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from typing import Any

import numpy as np

from predictor.champ import BatchChamp
from predictor.roadmap import RoadMap, load_sumo_net
from predictor.stack import PredictionStack
from predictor.tracker import Tracker
from roundabout_env.scenarios import get_scenario

DT = 0.1


def routes(road: RoadMap) -> list[np.ndarray]:
    """Centreline polylines (M, 2) of every origin-destination route of the map."""
    out = []
    for edges in road.od_routes().values():
        chain = [f"{edges[0]}_0"]
        for edge in edges[1:]:
            nxt = f"{edge}_0"
            conn = next(
                c for c in road.connections if c.from_lane == chain[-1] and c.to_lane == nxt
            )
            chain += [*conn.via, nxt]
        pts = np.vstack([road.lane(v).shape for v in chain])
        keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])
        out.append(pts[keep])
    return out


class Traffic:
    """N cars on the map's routes, each replaced by a new car when its route ends."""

    def __init__(self, road: RoadMap, n: int, seed: int = 0) -> None:
        self.paths = routes(road)
        self.cum = [np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
                    for p in self.paths]  # fmt: skip
        self.rng = np.random.default_rng(seed)
        self.route = np.arange(n) % len(self.paths)
        self.s = np.array([self.rng.uniform(0, self.cum[r][-1]) for r in self.route])
        self.v = self.rng.uniform(6.0, 10.0, n)
        self.gen = np.zeros(n, dtype=int)

    def frame(self) -> tuple[list[str], np.ndarray]:
        """Advance by DT; ids and noisy measurements ``(N, 3)`` of every car."""
        self.s += self.v * DT
        z = np.empty((len(self.s), 3))
        for i, r in enumerate(self.route):
            cum, pts = self.cum[r], self.paths[r]
            if self.s[i] >= cum[-1] - 1.0:  # route done: a new car starts the next route
                self.gen[i] += 1
                self.route[i] = r = (r + 1) % len(self.paths)
                cum, pts = self.cum[r], self.paths[r]
                self.s[i] = 0.0
            s = self.s[i]
            x, y = np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])
            x2, y2 = np.interp(s + 0.5, cum, pts[:, 0]), np.interp(s + 0.5, cum, pts[:, 1])
            z[i] = x, y, np.arctan2(y2 - y, x2 - x)
        z += self.rng.standard_normal(z.shape) * np.array([0.5, 0.5, 0.5])
        z[:, 2] = np.angle(np.exp(1j * z[:, 2]))
        ids = [f"{i}.{g}" for i, g in enumerate(self.gen)]
        return ids, z


class Bench:
    """One car count's traffic and stack, timed block by block (state kept between blocks)."""

    def __init__(self, road: RoadMap, n: int) -> None:
        self.traffic = Traffic(road, n)
        self.stack = PredictionStack(road, DT)
        self.t = 0.0
        for _ in range(round(20.0 / DT)):  # warm-up: births, particle sets filling up
            self.frame()

    def frame(self) -> int:
        """One sensor frame; the number of cars with an estimate."""
        f = self.stack.step(self.t, *self.traffic.frame())
        self.t += DT
        return len(f.ids)

    def block(self, seconds: float) -> dict[str, float]:
        """µs per car per frame, by part, over ``seconds`` of frames."""
        spent: dict[str, float] = defaultdict(float)
        clock = time.thread_time
        originals: list[tuple[type, str, Any]] = []
        for name, cls, meth in (("tracker", Tracker, "step"), ("CHAMP", BatchChamp, "update")):
            orig = getattr(cls, meth)

            def wrapper(*a: Any, _o: Any = orig, _n: str = name, **k: Any) -> Any:
                t0 = clock()
                try:
                    return _o(*a, **k)
                finally:
                    spent[_n] += clock() - t0

            setattr(cls, meth, wrapper)
            originals.append((cls, meth, orig))
        frames = round(seconds / DT)
        cars, elapsed = 0, 0.0
        try:
            for _ in range(frames):
                ids, z = self.traffic.frame()
                t0 = clock()
                f = self.stack.step(self.t, ids, z)
                elapsed += clock() - t0
                self.t += DT
                cars += len(f.ids)
        finally:
            for cls, meth, orig in originals:
                setattr(cls, meth, orig)
        per = 1e6 / cars
        out = {k: v * per for k, v in spent.items()}
        out["rest"] = elapsed * per - sum(out.values())
        out["total"] = elapsed * per
        out["frame_ms"] = 1e3 * elapsed / frames
        out["tracked"] = cars / frames
        return out


def compile_seconds() -> float:
    """Seconds of the first stack frame in a fresh process with an empty numba cache."""
    code = (
        "import time; t0 = time.perf_counter()\n"
        "import numpy as np\n"
        "from predictor.roadmap import load_sumo_net\n"
        "from predictor.stack import PredictionStack\n"
        "from roundabout_env.scenarios import get_scenario\n"
        "road = load_sumo_net(get_scenario('paper').net_file)\n"
        "t1 = time.perf_counter(); s = PredictionStack(road, 0.1)\n"
        "z = np.array([[road.arms[0].entry_point[0], road.arms[0].entry_point[1], 0.0]])\n"
        "for k in range(12): s.step(k * 0.1, ['a'], z + [[0.8 * k, 0, 0]])\n"
        "s.forecast()\n"
        "print(time.perf_counter() - t1)\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        got = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True)  # fmt: skip
    return float(got.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated s per block")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--cars", type=int, nargs="+", default=[10, 50, 200])
    args = ap.parse_args()
    road = load_sumo_net(get_scenario("paper").net_file)
    print(f"first frame with compilation (fresh process, empty cache): {compile_seconds():.1f} s")
    benches = {n: Bench(road, n) for n in args.cars}
    blocks: dict[int, list[dict[str, float]]] = {n: [] for n in args.cars}
    for _ in range(args.rounds):  # car counts take turns, so a slow spell hits them alike
        for n, bench in benches.items():
            blocks[n].append(bench.block(args.seconds))
    print(f"µs per car per frame (tracker + CHAMP + context), paper map, 10 Hz; best and median "
          f"of {args.rounds} blocks of {args.seconds:g} s:")  # fmt: skip
    print(f"{'cars':>6} {'tracked':>8} {'tracker':>8} {'CHAMP':>8} {'rest':>8} {'total':>8} "
          f"{'median':>8} {'ms/frame':>9}")  # fmt: skip
    best, median = {}, {}
    for n in args.cars:
        ranked = sorted(blocks[n], key=lambda r: r["total"])
        r = best[n] = ranked[0]
        median[n] = ranked[len(ranked) // 2]["total"]
        print(f"{n:6d} {r['tracked']:8.1f} {r['tracker']:8.2f} {r['CHAMP']:8.2f} {r['rest']:8.2f} "
              f"{r['total']:8.2f} {median[n]:8.2f} {r['frame_ms']:9.3f}")  # fmt: skip
    if 50 in best:
        got = best[50]["total"]
        print(f"at 50 cars: {got:.1f} µs per car per frame, best block (median {median[50]:.1f}; "
              f"target <= 20: {'MET' if got <= 20 else 'NOT MET'})")  # fmt: skip
    if len(best) > 1:
        lo, hi = min(best), max(best)
        ratio = best[hi]["total"] / best[lo]["total"]
        print(f"cost per car at {hi} cars / at {lo} cars: {ratio:.2f} (target: not rising, <= 1.1)")


if __name__ == "__main__":
    main()
