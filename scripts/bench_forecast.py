"""Benchmark: :meth:`Forecaster.forecast` per call at 1, 10, 50 and 200 cars.

Takes the cars of a paper-scenario recording at five moments (repeated to N, so every
zone of the roundabout is represented), and times, side by side in one run, per model
(the interaction-aware policy forecaster, each car alone, ``cv``, ``ctrv``): one call
for all N cars (the forecaster matches the lanes), the same with the lane match passed
in (as ``PredictionStack`` does: it matches every frame anyway), and N calls of one car
each (a Python loop over cars). Each time is the median of 5 runs of at least 0.2 s.
Also the numba kernels' compile time: the first call in a fresh process with an empty
cache (``NUMBA_CACHE_DIR`` in a temporary folder), and this process's first call, which
loads them from the on-disk cache.

Targets: the interaction-aware model (the default) at most 5 ms per call for 50 cars with
all their hypotheses; each car alone (:data:`~predictor.forecast.PREVIOUS_MODEL`) at most
0.3 ms for 10 cars and 1.5 ms for 50, per-car cost not rising with N. The scene is the
cars of several moments of the recording together (64 cars, repeated beyond), so cars
follow and yield to each other as in dense traffic.

Interaction-aware, measured on the 2-core VM while other jobs ran (medians; the
each-alone model in the same run for scale): 10 cars 0.44 ms (alone 0.41), 50 cars 3.3 ms
(1.1), 200 cars 21 ms (5.6). Its extra cost is the scene pass (every car's most likely
route, all cars together) and, per sigma point and step, the leaders that can matter; it
grows faster than linearly with the cars that share lanes.

The table below is of the each-alone model, from when it was the default:

Measured on the 2-core development VM (shared with other work, so +-30%; medians), 3 s
horizon at 0.1 s, 9 sigma points per policy hypothesis (1.8-2 hypotheses per car),
before (per-car Python around one numpy program: ``routes()`` per car, numpy over all
sigma points; its numbers measured back to back with these) and after (numba kernels):

====  =====================  ====================  ====================
cars  policy: before -> now  cv: before -> now     ctrv: before -> now
====  =====================  ====================  ====================
1     1.12 ms -> 0.045 ms    0.37 ms -> 0.010 ms   0.37 ms -> 0.014 ms
10    1.78 ms -> 0.16 ms     0.53 ms -> 0.042 ms   0.55 ms -> 0.056 ms
50    4.92 ms -> 0.72 ms     1.19 ms -> 0.19 ms    1.21 ms -> 0.25 ms
200   20.8 ms -> 2.76 ms     3.37 ms -> 0.77 ms    3.93 ms -> 1.00 ms
====  =====================  ====================  ====================

Per car the policy model costs 14-16 us from 10 cars on (the sigma points' eigen
decomposition ~2 us, the simulation ~9 us per hypothesis, one :class:`Hypothesis`
object ~1 us); a single car is dominated by the ~15 us of a call's fixed costs. The
kernels compile in about 10-12 s on first use on a machine (numba's on-disk cache), and
load from the cache in ~0.4 s. Usage::

    python scripts/bench_forecast.py [--cars 1 10 50 200] [--horizon 3]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from predictor.forecast import PREVIOUS_MODEL, Forecaster, ForecastParams
from predictor.lanematch import LaneMatcher
from predictor.roadmap import load_sumo_net
from roundabout_env.recorder import record
from roundabout_env.scenarios import get_scenario

MOMENTS = (150.0, 120.0, 90.0, 60.0, 30.0)

COLD_COMPILE = """
import time
import numpy as np
t0 = time.perf_counter()
from predictor.forecast import Forecaster
from predictor.roadmap import load_sumo_net
from roundabout_env.scenarios import get_scenario
road = load_sumo_net(get_scenario("paper").net_file)
t1 = time.perf_counter()
x = np.array([[0.0, 0.0, 0.0, 5.0, 0.0]])
p = np.diag([0.04, 0.04, 0.003, 0.1, 0.003])[None]
for model in ("policy", "cv", "ctrv"):
    Forecaster(road, model=model).forecast(x, p)
print(time.perf_counter() - t1)
"""


def median_time(fn: Callable[[], object], repeats: int = 5, min_time: float = 0.2) -> float:
    """Seconds per call, the median of ``repeats`` runs of at least ``min_time`` each."""
    runs = []
    for _ in range(repeats):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < min_time:
            fn()
            n += 1
        runs.append((time.perf_counter() - t0) / n)
    return float(np.median(runs))


def time_calls(
    fc: Forecaster, states: np.ndarray, covs: np.ndarray, match: tuple[np.ndarray, np.ndarray]
) -> tuple[int, float, float, float]:
    """Hypotheses, and seconds per call: batched, batched with ``match``, one call per car."""
    n = len(states)
    hyps = sum(len(h) for h in fc.forecast(states, covs))  # also builds the routes
    batched = median_time(lambda: fc.forecast(states, covs))
    matched = median_time(lambda: fc.forecast(states, covs, match=match))
    loop = median_time(lambda: [fc.forecast(states[i : i + 1], covs[i : i + 1]) for i in range(n)])
    return hyps, batched, matched, loop


def cold_compile_seconds() -> float:
    """First forecast calls (all three models) in a fresh process with an empty numba cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run(
            [sys.executable, "-c", COLD_COMPILE], env=env, capture_output=True, text=True,
            check=True,
        )  # fmt: skip
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cars", type=int, nargs="+", default=[1, 10, 50, 200])
    ap.add_argument("--horizon", type=float, default=3.0)
    args = ap.parse_args()
    sc = get_scenario("paper")
    road = load_sumo_net(sc.net_file)
    params = ForecastParams(horizon=args.horizon)
    tracks = record(sc, 200, seed=1, road=road)
    # the cars of several moments together: a dense scene in which cars follow and
    # yield to each other (the interaction-aware model's work grows with them)
    at = np.concatenate([np.flatnonzero(np.isclose(tracks.time, t)) for t in MOMENTS])
    cols = [tracks.x, tracks.y, tracks.heading, tracks.speed, tracks.yaw_rate]
    all_states = np.column_stack([np.asarray(c)[at] for c in cols])
    small = np.diag([0.04, 0.04, 0.003, 0.1, 0.003])
    t0 = time.perf_counter()
    Forecaster(road, params).forecast(all_states[:1], small[None])
    first_call = time.perf_counter() - t0
    matcher = LaneMatcher(road)
    print(f"paper scenario, the cars of t = {', '.join(f'{t:g}' for t in MOMENTS)} s "
          f"({len(at)}, repeated beyond); {args.horizon:g} s at 0.1 s")  # fmt: skip
    head = "batched (ms)   per car (us)   match passed (ms)   one call per car (ms)"
    models = {
        "policy, interaction-aware (default)": Forecaster(road, params),
        "policy, each car alone (PREVIOUS_MODEL)": Forecaster(
            road, replace(PREVIOUS_MODEL, horizon=args.horizon)
        ),
        "cv": Forecaster(road, params, "cv"),
        "ctrv": Forecaster(road, params, "ctrv"),
    }
    for model, fc in models.items():
        print(f"\nmodel {model}: {fc._points.num_points} sigma points per hypothesis")
        print(f"{'cars':>5} {'hyps':>5}   {head}")
        for n in args.cars:
            states = np.resize(all_states, (n, 5))
            covs = np.repeat(small[None], n, axis=0)
            lanes, _, along = matcher.match(states[:, :2], states[:, 2], params.max_angle)
            hyps, batched, matched, loop = time_calls(fc, states, covs, (lanes, along))
            print(
                f"{n:5d} {hyps:5d}   {batched * 1e3:12.3f}   {batched / n * 1e6:12.1f}   "
                f"{matched * 1e3:17.3f}   {loop * 1e3:21.3f}"
            )
    print(f"\nfirst call in this process (kernels from the cache): {first_call:.2f} s")
    cold = cold_compile_seconds()
    print(f"first calls with an empty cache (compiling the kernels): {cold:.1f} s")


if __name__ == "__main__":
    main()
