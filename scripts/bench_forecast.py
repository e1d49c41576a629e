"""Benchmark: forecasting 50 cars at once vs one call per car (a Python loop).

Takes the cars of a paper-scenario recording at one moment (repeated to 50, so every
zone of the roundabout is represented), and times :meth:`Forecaster.forecast` for all 50
in one call beside 50 calls of one car each, side by side in one run. The target is at
most 5 ms per 50-car call. Usage::

    python scripts/bench_forecast.py [--cars 50] [--horizon 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from predictor.forecast import Forecaster, ForecastParams
from predictor.roadmap import load_sumo_net
from roundabout_env.recorder import record
from roundabout_env.scenarios import get_scenario


def best_of(fn, repeats: int = 5, min_time: float = 0.5) -> float:  # type: ignore[no-untyped-def]
    """Seconds per call, the best of ``repeats`` runs of at least ``min_time`` each."""
    best = np.inf
    for _ in range(repeats):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < min_time:
            fn()
            n += 1
        best = min(best, (time.perf_counter() - t0) / n)
    return float(best)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cars", type=int, default=50)
    ap.add_argument("--horizon", type=float, default=3.0)
    args = ap.parse_args()
    sc = get_scenario("paper")
    road = load_sumo_net(sc.net_file)
    tracks = record(sc, 200, seed=1, road=road)
    rows = np.resize(np.flatnonzero(np.isclose(tracks.time, 150.0)), args.cars)
    states = np.column_stack(
        [
            tracks.x[rows],
            tracks.y[rows],
            tracks.heading[rows],
            tracks.speed[rows],
            tracks.yaw_rate[rows],
        ]
    )
    covs = np.repeat(np.diag([0.04, 0.04, 0.003, 0.1, 0.003])[None], args.cars, axis=0)
    fc = Forecaster(road, ForecastParams(horizon=args.horizon))
    fc.forecast(states, covs)  # warm the route cache
    hyps = sum(len(h) for h in fc.forecast(states, covs))
    batched = best_of(lambda: fc.forecast(states, covs))
    loop = best_of(
        lambda: [fc.forecast(states[i : i + 1], covs[i : i + 1]) for i in range(args.cars)]
    )
    print(
        f"{args.cars} cars, {hyps} hypotheses, {args.horizon:g} s at 0.1 s, "
        f"{fc._points.num_points} sigma points each"
    )
    print(f"batched, one call      : {batched * 1e3:7.2f} ms per call")
    slower = loop / batched
    print(
        f"loop, one call per car : {loop * 1e3:7.2f} ms per {args.cars} cars ({slower:.1f}x slower)"
    )

    verdict = "MET" if batched * 1e3 <= 5.0 else "NOT MET"
    print(f"target: at most 5 ms per call for {args.cars} cars -> {verdict}")


if __name__ == "__main__":
    main()
