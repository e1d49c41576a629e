"""Reproduce the paper's Figures 6-9: CHAMP policy segments on a car's trajectory.

Records the paper scenario, picks two complete passages, and draws the segments CHAMP
finds (green lane keep, red merge, black dots at change points):

- ``figure6_7_clean.png``: two clean tracks (Figures 6 and 7);
- ``figure8_noisy.png``: the first track with the paper's measurement noise, segmented as
  it is (Figure 8: noise breaks the segmentation);
- ``figure9_filtered.png``: the same noisy track through the UKF tracker, then segmented
  (Figure 9), both causal and smoothed.

Usage::

    python scripts/reproduce_policy_figures.py [--seed 1] [--out out]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from predictor.champ import segment_track
from predictor.estimation import run_filter
from predictor.policies import ESTIMATE_RESIDUALS, RAW_RESIDUALS, PolicyParams
from predictor.roadmap import RoadMap, load_sumo_net
from predictor.segmentation import merge_runs
from predictor.tracks import noisify
from roundabout_env.plotting import (
    POLICY_COLOURS,
    frame_roundabout,
    new_figure,
    ring_centre_handle,
    save_figure,
)
from roundabout_env.recorder import complete_passages, record
from roundabout_env.scenarios import get_scenario


def panel(fig: Figure, pos: int, road: RoadMap, xy, heading, speed, params, title: str) -> str:  # type: ignore[no-untyped-def]
    ax = fig.add_subplot(pos)
    segs = merge_runs(segment_track(xy, heading, speed, 0.1, road, None, params)[0])
    seq = " -> ".join(s.policy.replace("lane_keep", "keep") for s in segs)
    ax.set_title(f"{title}\n{seq}", fontsize=8)
    ax.tick_params(labelsize=7)
    frame_roundabout(ax, road, 2.2 * road.ring_radius + 8.0, centrelines=False)
    for seg in segs:
        rows = slice(seg.start, seg.end + 2)
        ax.plot(xy[rows, 0], xy[rows, 1], color=POLICY_COLOURS[seg.policy], lw=2.0)
        ax.plot(*xy[seg.start], "k.", ms=6)
    handles = [
        Line2D([], [], color=POLICY_COLOURS["lane_keep"], lw=2, label="CHAMP segment: lane keep"),
        Line2D([], [], color=POLICY_COLOURS["merge"], lw=2, label="CHAMP segment: merge"),
        Line2D([], [], ls="", marker=".", color="k", ms=6, label="segment start"),
        ring_centre_handle(),
    ]
    ax.legend(handles=handles, loc="upper left", fontsize=7)
    return seq


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="out")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sc = get_scenario("paper")
    road = load_sumo_net(sc.net_file)
    truth = record(sc, 200, seed=args.seed, road=road)
    ids = complete_passages(truth, road, 200)[:2]
    truth = truth.select(np.isin(truth.track_id, ids))
    noisy = noisify(truth, 0.5, 0.5, rng=np.random.default_rng(args.seed))
    causal, smooth = run_filter(noisy, road=road), run_filter(noisy, smooth=True)
    groups = dict(truth.groups())
    clean_p, est_p, raw_p = PolicyParams(), ESTIMATE_RESIDUALS, RAW_RESIDUALS

    fig = new_figure(10.0, 5.0)
    for k, tid in enumerate(ids):
        i = groups[tid]
        xy = np.column_stack([truth.x[i], truth.y[i]])
        seq = panel(fig, 121 + k, road, xy, truth.heading[i], truth.speed[i], clean_p,
                    f"Figure {6 + k}: clean track {tid}")  # fmt: skip
        print(f"clean track {tid}: {seq}")
    fig.tight_layout()
    save_figure(fig, out / "figure6_7_clean.png")

    i = groups[ids[0]]
    fig = new_figure(5.0, 5.0)
    xy = np.column_stack([noisy.x[i], noisy.y[i]])
    step = np.hypot(*np.diff(xy, axis=0).T) / 0.1
    seq = panel(fig, 111, road, xy, noisy.heading[i], np.concatenate([[step[0]], step]), raw_p,
                "Figure 8: noisy measurements, no filter")  # fmt: skip
    print(f"noisy track {ids[0]}: {seq}")
    fig.tight_layout()
    save_figure(fig, out / "figure8_noisy.png")

    fig = new_figure(10.0, 5.0)
    for k, (label, est) in enumerate((("causal map-aided UKF", causal), ("smoothed UKF", smooth))):
        seq = panel(fig, 121 + k, road, est.x[i, :2], est.x[i, 2], est.x[i, 3], est_p,
                    f"Figure 9: {label}")  # fmt: skip
        print(f"{label} track {ids[0]}: {seq}")
    fig.tight_layout()
    save_figure(fig, out / "figure9_filtered.png")
    print(f"figures -> {out}/figure6_7_clean.png, figure8_noisy.png, figure9_filtered.png")


if __name__ == "__main__":
    main()
