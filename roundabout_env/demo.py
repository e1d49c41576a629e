"""The demo: SUMO traffic through the whole prediction stack, a summary and a picture.

:func:`run_demo` records a scenario, adds the paper's measurement noise, and runs what an
automated car would run, step by step and causally, through the one
:class:`~predictor.stack.PredictionStack`: the map-aided tracker (IMM of CTRV UKFs),
online CHAMP for every car, the route context (entry arm, exits passed), and the
forecaster every second. It returns the summary
(estimation error, merge-segment F1 of the online policies, forecast error against the
truth) and draws one moment of it: each car's measurements, estimate with its 95% ellipse,
CHAMP's current policy (green lane keep, red merge) and forecast hypotheses.

This is the demo of the prediction library; the Gymnasium environment's episode demo
comes with the environment.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from predictor.forecast import Hypothesis
from predictor.roadmap import load_sumo_net
from predictor.segment_metrics import SegmentScore
from predictor.stack import PredictionStack
from predictor.tracks import noisify
from roundabout_env.plotting import (
    POLICY_COLOURS,
    covariance_ellipse,
    frame_roundabout,
    new_figure,
    save_figure,
)
from roundabout_env.recorder import record
from roundabout_env.scenarios import Scenario


@dataclass(frozen=True)
class DemoSummary:
    """What the demo measured (errors against SUMO ground truth)."""

    scenario: str
    seconds: float
    cars: int
    estimation_error: float
    online_policy_agreement: float
    merge_f1: float
    forecast_fde: float
    forecasts: int
    picture_time: float

    def lines(self) -> list[str]:
        """The summary, one finding per line."""
        return [
            f"{self.seconds:g} s of '{self.scenario}' traffic, {self.cars} cars, observed with "
            "the paper's noise (0.5 m, 0.5 rad) and run through the prediction stack causally:",
            "  tracker (map-aided IMM of CTRV UKFs): mean position error "
            f"{self.estimation_error:.3f} m",
            f"  CHAMP: current policy right on {100 * self.online_policy_agreement:.1f}% of rows "
            f"online; merge segments of each car's history F1 {self.merge_f1:.3f}",
            f"  forecasts: {self.forecasts} of 3 s, most likely hypothesis off by "
            f"{self.forecast_fde:.2f} m at 3 s on average",
        ]


def run_demo(
    scenario: Scenario, seconds: float, seed: int, picture: str | Path | None = None
) -> DemoSummary:
    """Run the demo (see the module docstring); write the picture if a path is given."""
    road = load_sumo_net(scenario.net_file)
    truth = record(scenario, seconds, seed, road=road)
    noisy = noisify(truth, 0.5, 0.5, rng=np.random.default_rng(seed))
    dt = truth.time_step()
    tick = np.rint(truth.time / dt).astype(np.int64)
    stack = PredictionStack(road, dt)
    steps = stack.forecaster.params.steps if stack.forecaster else 0
    online: dict[int, str] = {}
    found: dict[int, str] = {}  # row -> policy of CHAMP's MAP segment of the car's history
    errors: list[float] = []
    fde: list[float] = []
    row_of = {(str(truth.track_id[i]), int(tick[i])): i for i in range(len(truth))}
    t0 = int(tick.min())
    picture_tick = int(t0 + (tick.max() - t0) // 2)
    scene: tuple[FloatArrays, list[list[Hypothesis]], list[str]] | None = None
    every = round(1.0 / dt)
    for step in stack.frames(noisy):
        f = step.frame
        k = t0 + round((f.time - noisy.time.min()) / dt)
        policies = f.policies
        for i, row in enumerate(step.car_rows.tolist()):
            if row >= 0:  # measured now: the answers of this frame are the causal ones
                online[row] = policies[i]
                errors.append(float(np.hypot(f.x[i, 0] - truth.x[row], f.x[i, 1] - truth.y[row])))
        if (k % every == 0 or k == picture_tick) and f.ids:
            hyps = stack.forecast(f)
            for i, car in enumerate(f.ids):
                later = row_of.get((car, k + steps))
                if later is not None and k % every == 0:
                    end = hyps[i][0].mean[-1]
                    fde.append(float(np.hypot(end[0] - truth.x[later], end[1] - truth.y[later])))
            if k == picture_tick:
                scene = ((f.x, f.P, step.rows), hyps, policies)
        for car, segments in step.ended.items():  # CHAMP's MAP segmentation of the history
            samples = step.ended_rows[car]
            for seg in segments:
                for r in samples[seg.start : seg.end + 1].tolist():
                    if r >= 0:
                        found[r] = seg.policy
    labels = truth.policy
    assert labels is not None  # the recorder writes the ground-truth policy
    score = SegmentScore()
    for _, idx in truth.groups():
        seen = [int(i) for i in idx if int(i) in found and int(i) in online]
        if len(seen) > 1:
            score.add([str(labels[i]) for i in seen], [found[i] for i in seen],
                      [online[i] for i in seen], dt)  # fmt: skip
    agree = np.mean([online[i] == labels[i] for i in online]) if online else float("nan")
    summary = DemoSummary(
        scenario.name, seconds, len(truth.track_ids()), float(np.mean(errors)), float(agree),
        score.f1, float(np.mean(fde)) if fde else float("nan"), len(fde), picture_tick * dt,
    )  # fmt: skip
    if picture is not None and scene is not None:
        _draw(scene, noisy, tick, picture_tick, road, picture, summary)
    return summary


FloatArrays = tuple[np.ndarray, np.ndarray, np.ndarray]


def _draw(scene, noisy, tick, k, road, path, summary) -> None:  # type: ignore[no-untyped-def]
    (x, p, _), hyps, policies = scene
    fig = new_figure(8.0)
    ax = fig.add_subplot()
    frame_roundabout(ax, road, 2.6 * road.ring_radius + 12.0, centrelines=False)
    recent = (tick > k - 20) & (tick <= k)
    ax.plot(
        noisy.x[recent], noisy.y[recent], ".", ms=2, color="#9ab7dd", label="measurements (2 s)"
    )
    for i in range(len(x)):
        colour = POLICY_COLOURS[policies[i]]
        ax.add_patch(covariance_ellipse(x[i, :2], p[i, :2, :2], colour, lw=1.2))
        ax.plot(*x[i, :2], "o", ms=4, color=colour)
        for h in hyps[i]:
            ax.plot(h.mean[:, 0], h.mean[:, 1], color="#7b3294", alpha=0.25 + 0.75 * h.probability,
                    lw=0.6 + 2.4 * h.probability)  # fmt: skip
    ax.plot([], [], "o", color=POLICY_COLOURS["lane_keep"], label="estimate, CHAMP: lane keep")
    ax.plot([], [], "o", color=POLICY_COLOURS["merge"], label="estimate, CHAMP: merge")
    ax.plot([], [], color="#7b3294", lw=2, label="3 s forecasts (width: probability)")
    handles, labels = ax.get_legend_handles_labels()
    handles.append(covariance_ellipse(np.zeros(2), np.eye(2), "0.3", lw=1.2))  # legend only
    labels.append("95% position ellipse of the estimate")
    handles.append(Line2D([], [], ls="", marker="+", color="0.5", ms=6))
    labels.append("ring centre")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(handles, labels, loc="lower left", fontsize=8)
    ax.set_title(f"{summary.scenario}: the prediction stack at t = {summary.picture_time:.1f} s")
    fig.tight_layout()
    save_figure(fig, path)
