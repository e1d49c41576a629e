"""Reproduce the paper's Figures 11 and 12: forecast trajectories of one car.

Records the paper scenario, adds the paper's measurement noise, filters it (causal
map-aided UKF) and forecasts a car 3 s ahead twice: just after it left the ring
(``figure11_after_exit.png``) and while it drives inside the ring
(``figure12_in_ring.png``). Each hypothesis is drawn with its 95% position ellipses, its
colour and width by probability; the observed past is blue and the true future green.
Usage::

    python scripts/reproduce_forecast_figures.py [--seed 1] [--out out]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib import cm

from predictor.roadmap import load_sumo_net
from predictor.stack import PredictionStack
from predictor.tracks import noisify
from roundabout_env.plotting import (
    ELLIPSE_LEGEND,
    covariance_ellipse,
    ellipse_handle,
    frame_roundabout,
    new_figure,
    ring_centre_handle,
    save_figure,
)
from roundabout_env.recorder import complete_passages, record
from roundabout_env.scenarios import get_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="out")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sc = get_scenario("paper")
    road = load_sumo_net(sc.net_file)
    truth = record(sc, 120, seed=args.seed, road=road)
    tid = complete_passages(truth, road, 120)[0]
    truth = truth.select(truth.track_id == tid)
    noisy = noisify(truth, 0.5, 0.5, rng=np.random.default_rng(args.seed))
    kinds = [road.lane(str(lane)).kind for lane in truth.lane_id]
    exit_row = kinds.index("exit") + 10
    ring_rows = [i for i, k in enumerate(kinds) if k == "ring"]
    ring_row = ring_rows[len(ring_rows) // 3]
    views = {
        exit_row: ("figure11_after_exit.png", "Figure 11: after the exit"),
        ring_row: ("figure12_in_ring.png", "Figure 12: inside the ring"),
    }
    # the prediction stack, causally: map-aided tracker, online CHAMP, route context
    stack = PredictionStack(road, 0.1)
    est = np.full((len(noisy), 5), np.nan)
    forecasts: dict[int, list] = {}
    for step in stack.frames(noisy):
        f = step.frame
        for i, row in enumerate(step.car_rows.tolist()):
            if row >= 0:
                est[row] = f.x[i]
                if row in views:
                    forecasts[row] = stack.forecast(f, np.array([i]))[0]
    for row, (name, title) in views.items():
        hyps = forecasts[row]
        past = slice(max(0, row - 40), row + 1)
        fut = slice(row + 1, row + 31)
        fig = new_figure(6.5)
        ax = fig.add_subplot()
        ax.set_title(f"{title}: 3 s forecast of car {tid}")
        # the view: the car's last 4 s, its true future and every hypothesis with its ellipses
        pts = [np.column_stack([noisy.x[past], noisy.y[past]]),
               np.column_stack([truth.x[fut], truth.y[fut]])]  # fmt: skip
        for h in hyps:
            half = np.sqrt(np.maximum(np.linalg.eigvalsh(h.cov), 0.0) * 5.991).max(axis=1)
            pts += [h.mean - half[:, None], h.mean + half[:, None]]
        lo, hi = np.vstack(pts).min(axis=0), np.vstack(pts).max(axis=0)
        span = max(float(np.max(hi - lo)) / 2 + 6.0, 20.0)
        frame_roundabout(ax, road, span, centrelines=False, centre=(lo + hi) / 2)
        ax.plot(noisy.x[past], noisy.y[past], ".", ms=3, color="#7fa7d9",
                label="measurements (last 4 s)")  # fmt: skip
        ax.plot(est[past, 0], est[past, 1], color="#1f77b4", lw=1.5, label="UKF estimate")
        ax.plot(truth.x[fut], truth.y[fut], "--", color="#2ca02c", lw=2.0, zorder=5,
                label="true future (3 s)")  # fmt: skip
        for h in hyps:
            colour = cm.plasma(0.85 * (1.0 - h.probability))
            label = f"forecast {h.name.replace('_', ' ')}: p = {h.probability:.2f}"
            ax.plot(*h.mean.T, color=colour, lw=1.0 + 3.0 * h.probability, label=label)
            for j in range(4, len(h.mean), 5):
                ax.add_patch(covariance_ellipse(h.mean[j], h.cov[j], colour, lw=0.8))
        handles, _ = ax.get_legend_handles_labels()
        handles.append(ellipse_handle("95% position ellipses of each hypothesis, every 0.5 s"))
        if np.all(np.abs(road.centre - (lo + hi) / 2) < span):  # the ring's centre is in view
            handles.append(ring_centre_handle())
        # below the map, where it hides nothing
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2,
                  fontsize=8, handler_map=ELLIPSE_LEGEND)  # fmt: skip
        save_figure(fig, out / name)
        print(
            f"{title}: "
            + ", ".join(f"{h.name} p={h.probability:.2f}" for h in hyps)
            + f" -> {out / name}"
        )


if __name__ == "__main__":
    main()
