"""Tune the tracker's process noise on more than one roundabout geometry.

Records ground truth on the shipped scenarios (``paper``, ``three-arm``, ``two-lane``) for
several seeds, adds the paper's measurement noise (eq. 14: std 0.5 m, 0.5 rad), and
filters every complete passage with each candidate :class:`~predictor.tracker.FilterParams`.
It prints the causal average and max Euclidean error per scenario and over all, the
speed and yaw-rate RMSE, and the average position NEES, so the defaults in
``predictor/tracker.py`` can be checked by anyone::

    python scripts/tune_ukf.py              # the candidates below, 3 scenarios x 2 seeds
    python scripts/tune_ukf.py --seconds 600 --seeds 1 2 3

Rows are sorted by the mean of the per-scenario average errors (lower is better).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from predictor.estimation import run_filter
from predictor.metrics import summarise
from predictor.roadmap import RoadMap, load_sumo_net
from predictor.tracker import FilterParams
from predictor.tracks import Tracks, noisify
from roundabout_env.recorder import complete_passages, record
from roundabout_env.scenarios import get_scenario

MODES3 = ((0.3, 0.05), (8.0, 0.1), (2.0, 2.0))
CANDIDATES: dict[str, tuple[FilterParams, bool]] = {
    # the paper's filter: one CTRV UKF, process noise tuned for turns or for straights
    "ukf a=5 w=1.5": (FilterParams.single(5.0, 1.5), False),
    "ukf a=2 w=1.5": (FilterParams.single(2.0, 1.5), False),
    "ukf a=0.5 w=0.1": (FilterParams.single(0.5, 0.1), False),
    # IMMs
    "imm2 (.5,.1)(5,2)": (
        FilterParams(
            modes=((0.5, 0.1), (5.0, 2.0)), mode_switch=(0.05, 0.2), mode_prior=(0.5, 0.5)
        ),
        False,
    ),
    "imm3 default": (FilterParams(), False),
    "imm3 switch x4": (FilterParams(mode_switch=(0.2, 0.8, 0.8)), False),
    "imm3 turn (3,3)": (FilterParams(modes=((0.3, 0.05), (8.0, 0.1), (3.0, 3.0))), False),
    # map aid on the default IMM
    "imm3 + map": (FilterParams(), True),
    "imm3 + map lane 0.2/0.05": (FilterParams(lane_std=0.2, lane_heading_std=0.05), True),
    "imm3 + map lane 0.4/0.2": (FilterParams(lane_std=0.4, lane_heading_std=0.2), True),
}


def dataset(name: str, seconds: float, seed: int) -> tuple[Tracks, Tracks, RoadMap]:
    """Truth and noisy tracks of the complete passages of one recording."""
    sc = get_scenario(name)
    road = load_sumo_net(sc.net_file)
    truth = record(sc, seconds, seed=seed, road=road)
    noisy = noisify(truth, 0.5, 0.5, rng=np.random.default_rng(1000 + seed))
    keep = np.isin(truth.track_id, complete_passages(truth, road, seconds))
    return truth.select(keep), noisy.select(keep), road


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["paper", "three-arm", "two-lane"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[11, 12])
    ap.add_argument("--seconds", type=float, default=300.0)
    ap.add_argument("--only", nargs="*", help="candidate names to run (default: all)")
    args = ap.parse_args()
    data = {
        (name, seed): dataset(name, args.seconds, seed)
        for name in args.scenarios
        for seed in args.seeds
    }
    vehicles = {
        n: sum(len(data[(n, s)][0].track_ids()) for s in args.seeds) for n in args.scenarios
    }
    print("complete passages per scenario: " + ", ".join(f"{n} {v}" for n, v in vehicles.items()))
    rows = []
    for label, (params, use_map) in CANDIDATES.items():
        if args.only and label not in args.only:
            continue
        t0 = time.perf_counter()
        per = {}
        for name in args.scenarios:
            est, cov, truth_rows = [], [], []
            for seed in args.seeds:
                truth, noisy, road = data[(name, seed)]
                e = run_filter(noisy, params, road if use_map else None)
                est.append(e.x[e.causal])
                cov.append(e.P[e.causal])
                truth_rows.append(truth.select(e.causal))
            tr = truth_rows
            per[name] = summarise(
                np.concatenate(est),
                np.concatenate(cov),
                np.concatenate([np.column_stack([t.x, t.y]) for t in tr]),
                np.concatenate([t.heading for t in tr]),
                np.concatenate([t.speed for t in tr if t.speed is not None]),
                np.concatenate([t.yaw_rate for t in tr if t.yaw_rate is not None]),
            )
        score = float(np.mean([s.euclidean_mean for s in per.values()]))
        rows.append((score, label, per, time.perf_counter() - t0))
    rows.sort(key=lambda r: r[0])
    head = " | ".join(f"{n:>18s}" for n in args.scenarios)
    print(f"{'candidate':28s} {'mean':>6s} | {head} | {'v rmse':>6s} {'w rmse':>6s} {'NEES':>5s}")
    for score, label, per, _ in rows:
        cells = " | ".join(
            f"avg {s.euclidean_mean:.3f} max {s.euclidean_max:.2f}" for s in per.values()
        )
        v = np.mean([s.speed_rmse for s in per.values()])
        w = np.mean([s.yaw_rate_rmse for s in per.values()])
        nees = np.mean([s.nees_mean for s in per.values()])
        print(f"{label:28s} {score:6.3f} | {cells} | {v:6.2f} {w:6.3f} {nees:5.2f}")


if __name__ == "__main__":
    main()
