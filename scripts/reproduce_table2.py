"""Reproduce the paper's Table 2 and Figures 3-4 (UKF tracking on the paper's roundabout).

Steps, all seeded:

1. record SUMO ground truth on the ``paper`` scenario (medium traffic) and keep the
   complete passages (approach, ring, exit);
2. add the paper's process noise (eq. 13: variances 0.01 on acceleration and yaw
   acceleration, :func:`predictor.tracks.perturb_process`): this is the new ground truth;
3. add the paper's measurement noise (eq. 14: variance 0.5^2 on x, y and heading);
4. estimate with the paper's single CTRV UKF, the project's IMM of CTRV UKFs (default),
   the IMM with map aid, and the IMM smoothed offline;
5. print Table 2's columns (average and max lateral, longitudinal and Euclidean error,
   lateral/longitudinal in the true vehicle's frame) for three vehicles and over all of
   them, beside the paper's values, with speed and yaw-rate RMSE and the position NEES.

Causal rows only for the filters: each track's first ``init_samples - 1`` rows, which are
estimated from the measurements its filter was initialised with, are left out (the
smoother uses whole tracks, so all its rows count). ``max`` over all vehicles is the
largest error of any row; the paper's maxima are per vehicle, so the mean and the
median of the per-vehicle maxima are printed too.

Figures (PNG, into ``--out``): ``figure3_trajectory.png`` (clean, noisy, filtered track of
vehicle V1) and ``figure4_speed_yaw_rate.png`` (its speed and yaw rate, truth vs estimate).

Usage::

    python scripts/reproduce_table2.py [--seconds 600] [--seed 1] [--out out]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from predictor.estimation import run_filter
from predictor.metrics import nees_interval, position_errors, position_nees, summarise
from predictor.roadmap import load_sumo_net
from predictor.tracker import PAPER_UKF, FilterParams
from predictor.tracks import Tracks, noisify, perturb_process
from roundabout_env.plotting import frame_roundabout, new_figure, ring_centre_handle, save_figure
from roundabout_env.recorder import complete_passages, record
from roundabout_env.scenarios import get_scenario

PAPER_TABLE2 = {
    "V1": [0.27, 0.97, 0.27, 1.41, 0.43, 1.43],
    "V2": [0.22, 1.24, 0.21, 0.68, 0.35, 1.25],
    "V3": [0.26, 0.94, 0.29, 1.55, 0.43, 1.63],
}
COLUMNS = ["avg lat", "max lat", "avg lon", "max lon", "avg euc", "max euc"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="out", help="folder for the figures")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    sc = get_scenario("paper")
    road = load_sumo_net(sc.net_file)
    clean = record(sc, args.seconds, seed=args.seed, road=road)
    clean = clean.select(np.isin(clean.track_id, complete_passages(clean, road, args.seconds)))
    rng = np.random.default_rng(args.seed)
    truth = perturb_process(clean, 0.1, 0.1, rng=rng)
    noisy = noisify(truth, 0.5, 0.5, rng=rng)
    ids = truth.track_ids()
    print(
        f"paper scenario, {args.seconds:g} s, seed {args.seed}: {len(ids)} complete passages; "
        "process noise var 0.01 (eq. 13), measurement noise var 0.25 (eq. 14)\n"
    )
    imm = FilterParams()
    methods: dict[str, tuple[FilterParams, bool, bool]] = {
        "paper UKF (one CTRV UKF)": (
            dataclasses.replace(PAPER_UKF, init_samples=imm.init_samples),
            False,
            False,
        ),
        "IMM of CTRV UKFs": (imm, False, False),
        "IMM + map": (imm, True, False),
        "IMM smoothed (offline)": (imm, False, True),
    }
    lo, hi = nees_interval(len(ids))
    truth_xy = np.column_stack([truth.x, truth.y])
    groups = dict(truth.groups())
    v1 = ids[0]
    figure_est = None
    for label, (params, use_map, smooth) in methods.items():
        t0 = time.perf_counter()
        est = run_filter(noisy, params, road if use_map else None, smooth)
        elapsed = time.perf_counter() - t0
        use = np.ones(len(truth), bool) if smooth else est.causal
        lat, lon, euc = position_errors(est.x[:, :2], truth_xy, truth.heading)
        print(f"== {label}  ({elapsed:.1f} s for {len(truth)} rows)")
        print(f"{'':22s}" + "".join(f"{c:>9s}" for c in COLUMNS))
        for name, tid in zip(("V1", "V2", "V3"), ids[:3], strict=False):
            rows = groups[tid][use[groups[tid]]]
            vals = [lat[rows].mean(), lat[rows].max(), lon[rows].mean(), lon[rows].max(),
                    euc[rows].mean(), euc[rows].max()]  # fmt: skip
            print(f"{name + ' (track ' + tid + ')':22s}" + "".join(f"{v:9.3f}" for v in vals))
            print(f"{'  paper ' + name:22s}" + "".join(f"{v:9.2f}" for v in PAPER_TABLE2[name]))
        s = summarise(est.x[use], est.P[use], truth_xy[use], truth.heading[use],
                      _col(truth, "speed")[use], _col(truth, "yaw_rate")[use])  # fmt: skip
        print(f"{f'all {len(ids)} vehicles':22s}" + "".join(f"{v:9.3f}" for v in s.as_row()))
        per_max = np.array([euc[groups[t][use[groups[t]]]].max() for t in ids])
        print(
            f"  per-vehicle max Euclidean: mean {per_max.mean():.2f} m, median "
            f"{np.median(per_max):.2f} m (paper 1.25-1.63 m)"
        )
        nees = position_nees(est.x[use, :2], truth_xy[use], est.P[use, :2, :2])
        per_vehicle_nees = np.array([nees[np.flatnonzero(use[groups[t]])].mean() for t in ids])
        inside = lo <= s.nees_mean <= hi
        print(
            f"  speed RMSE {s.speed_rmse:.2f} m/s, yaw-rate RMSE {s.yaw_rate_rmse:.3f} rad/s, "
            f"heading RMSE {s.heading_rmse:.3f} rad"
        )
        print(
            f"  position NEES: average {s.nees_mean:.2f} (95% interval for {len(ids)} vehicles "
            f"[{lo:.2f}, {hi:.2f}]: {'inside' if inside else 'OUTSIDE'}); per-vehicle averages "
            f"median {np.median(per_vehicle_nees):.2f}\n"
        )
        if label == "IMM of CTRV UKFs":
            figure_est = est
    assert figure_est is not None
    _figures(clean, truth, noisy, figure_est, groups[v1], road, out)
    print(f"figures -> {out / 'figure3_trajectory.png'}, {out / 'figure4_speed_yaw_rate.png'}")


def _col(tracks: Tracks, name: str) -> np.ndarray:
    value = getattr(tracks, name)
    assert value is not None
    return np.asarray(value)


def _figures(clean, truth, noisy, est, rows, road, out: Path) -> None:  # type: ignore[no-untyped-def]
    fig = new_figure(7.0)
    ax = fig.add_subplot()
    ax.set_title("Figure 3: tracking one vehicle through the roundabout")
    # the roundabout and the ends of its arms
    frame_roundabout(ax, road, 2.4 * road.ring_radius + 10.0, centrelines=False)
    ax.plot(noisy.x[rows], noisy.y[rows], ".", ms=2, color="#1f77b4", label="noisy measurement")
    ax.plot(truth.x[rows], truth.y[rows], color="#2ca02c", lw=1.5, label="ground truth")
    ax.plot(est.x[rows, 0], est.x[rows, 1], color="#d62728", lw=1.2, label="UKF (IMM) estimate")
    handles, _ = ax.get_legend_handles_labels()
    ax.legend(handles=[*handles, ring_centre_handle()], loc="upper right")
    save_figure(fig, out / "figure3_trajectory.png")

    fig = new_figure(8.0, 6.0)
    t = truth.time[rows] - truth.time[rows][0]
    ax1 = fig.add_subplot(2, 1, 1)
    ax2 = fig.add_subplot(2, 1, 2, sharex=ax1)
    ax1.plot(t, truth.speed[rows], color="#2ca02c", label="ground truth (SUMO, process noise)")
    ax1.plot(t, est.x[rows, 3], color="#d62728", label="UKF (IMM) estimate")
    ax1.set_ylabel("speed [m/s]")
    ax1.legend(loc="best", fontsize=8)
    ax2.plot(t, truth.yaw_rate[rows], color="#2ca02c", label="ground truth (SUMO, process noise)")
    ax2.plot(t, est.x[rows, 4], color="#d62728", label="UKF (IMM) estimate")
    ax2.set_ylabel("yaw rate [rad/s]")
    ax2.set_xlabel("time since the vehicle's first measurement [s]")
    ax2.legend(loc="best", fontsize=8)
    ax1.set_title("Figure 4: estimated speed and yaw rate of the vehicle of Figure 3")
    fig.tight_layout()
    save_figure(fig, out / "figure4_speed_yaw_rate.png")
    _ = clean


if __name__ == "__main__":
    main()
