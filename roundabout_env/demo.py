"""The demo: SUMO traffic through the whole prediction stack, a summary and a picture.

:func:`run_demo` records a scenario, adds the paper's measurement noise, and runs what an
automated car would run, step by step and causally, through the one
:class:`~predictor.stack.PredictionStack`: the map-aided tracker (IMM of CTRV UKFs),
online CHAMP for every car, the route context (entry arm, exits passed), and the
forecaster every second. It returns the summary
(estimation error, merge-segment F1 of the online policies, forecast error against the
truth) and draws one moment of it: each car's measurements, estimate with its 95% ellipse,
CHAMP's current policy (green lane keep, red merge) and forecast hypotheses, beside a zoom
on one merging car where its ellipse and each hypothesis, with its probability, can be
read.

The moment is chosen by :func:`moment_key`, the same rule on any scenario: among the
whole seconds at which forecasts run, one where a car is in CHAMP's merge policy online,
preferably one that truly merges (SUMO's label), whose hypotheses can be told apart (the
most of them whose 3 s positions are apart, see :func:`distinct_hypotheses`), with the
most hypotheses, then the nearest to the middle of the recording. Without any merging
car it is the middle.

This is the demo of the prediction library; the Gymnasium environment's episode demo
comes with the environment.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle

from predictor.forecast import Hypothesis
from predictor.roadmap import load_sumo_net
from predictor.segment_metrics import SegmentScore
from predictor.stack import PredictionStack
from predictor.tracks import Tracks, noisify
from roundabout_env.plotting import (
    ELLIPSE_LEGEND,
    POLICY_COLOURS,
    covariance_ellipse,
    draw_map,
    ellipse_handle,
    new_figure,
    ring_centre_handle,
    save_figure,
)
from roundabout_env.recorder import record
from roundabout_env.scenarios import Scenario

#: Colours of a zoomed car's hypotheses, most likely first (not CHAMP's green and red).
HYPOTHESIS_COLOURS = ("#1f77b4", "#ff7f0e", "#8c564b", "#17becf", "#bcbd22", "#e377c2")
FORECAST_COLOUR = "#7b3294"
MEASUREMENT_COLOUR = "#6f9fd8"


@dataclass(frozen=True)
class DemoSummary:
    """What the demo measured (errors against SUMO ground truth).

    ``picture_car`` is the car of the zoom (None: no car was merging), ``picture_truth``
    its ground-truth policy at the picture's moment.
    """

    scenario: str
    seconds: float
    cars: int
    estimation_error: float
    online_policy_agreement: float
    merge_f1: float
    forecast_fde: float
    forecasts: int
    picture_time: float
    picture_car: str | None = None
    picture_truth: str | None = None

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


def moment_key(
    merging: bool, truly_merging: bool, distinct: int, hypotheses: int, from_middle: float
) -> tuple[bool, bool, int, int, float]:
    """How good a moment is for the picture (larger is better).

    Args:
        merging: Some car is in CHAMP's merge policy online.
        truly_merging: That car (the zoom's) merges in the ground truth too.
        distinct: That car's hypotheses that can be told apart (:func:`distinct_hypotheses`).
        hypotheses: All its hypotheses.
        from_middle: Distance of the moment from the middle of the recording, s.
    """
    if not merging:
        return (False, False, 0, 0, -from_middle)
    return (True, truly_merging, distinct, hypotheses, -from_middle)


def distinct_hypotheses(hyps: list[Hypothesis], apart: float = 2.0) -> int:
    """How many of ``hyps`` end (at the horizon) ``apart`` m or more from every likelier one.

    Routes that share the next 3 s (three exits still ahead on the ring) count once.
    """
    ends: list[np.ndarray] = []
    for h in sorted(hyps, key=lambda h: -h.probability):
        end = h.mean[-1]
        if all(float(np.hypot(*(end - e))) >= apart for e in ends):
            ends.append(end)
    return len(ends)


@dataclass(frozen=True)
class _Scene:
    """One moment of the run, as the picture needs it."""

    tick: int
    ids: tuple[str, ...]
    x: np.ndarray  # (N, 5)
    P: np.ndarray  # (N, 5, 5)
    policies: list[str]
    hyps: list[list[Hypothesis]]
    car: int | None  # index of the zoomed car
    truth: str | None  # its ground-truth policy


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
    labels = truth.policy
    assert labels is not None  # the recorder writes the ground-truth policy
    online: dict[int, str] = {}
    found: dict[int, str] = {}  # row -> policy of CHAMP's MAP segment of the car's history
    errors: list[float] = []
    fde: list[float] = []
    row_of = {(str(truth.track_id[i]), int(tick[i])): i for i in range(len(truth))}
    t0 = int(tick.min())
    middle = t0 + (tick.max() - t0) / 2
    scene: _Scene | None = None
    best: tuple[bool, bool, int, int, float] | None = None
    every = round(1.0 / dt)
    for step in stack.frames(noisy):
        f = step.frame
        k = t0 + round((f.time - noisy.time.min()) / dt)
        policies = f.policies
        for i, row in enumerate(step.car_rows.tolist()):
            if row >= 0:  # measured now: the answers of this frame are the causal ones
                online[row] = policies[i]
                errors.append(float(np.hypot(f.x[i, 0] - truth.x[row], f.x[i, 1] - truth.y[row])))
        if k % every == 0 and f.ids:
            hyps = stack.forecast(f)
            for i, car in enumerate(f.ids):
                later = row_of.get((car, k + steps))
                if later is not None:
                    end = hyps[i][0].mean[-1]
                    fde.append(float(np.hypot(end[0] - truth.x[later], end[1] - truth.y[later])))
            zoomed, of_car = _best_car(step.car_rows, policies, hyps, labels,
                                       f.merge_probability)  # fmt: skip
            key = moment_key(*of_car, abs(k - middle) * dt)
            if best is None or key > best:
                true = None if zoomed is None else str(labels[step.car_rows[zoomed]])
                best = key
                scene = _Scene(k, f.ids, f.x, f.P, policies, hyps, zoomed, true)
        for car_id, segments in step.ended.items():  # CHAMP's MAP segmentation of the history
            samples = step.ended_rows[car_id]
            for seg in segments:
                for r in samples[seg.start : seg.end + 1].tolist():
                    if r >= 0:
                        found[r] = seg.policy
    score = SegmentScore()
    for _, idx in truth.groups():
        seen = [int(i) for i in idx if int(i) in found and int(i) in online]
        if len(seen) > 1:
            score.add([str(labels[i]) for i in seen], [found[i] for i in seen],
                      [online[i] for i in seen], dt)  # fmt: skip
    agree = np.mean([online[i] == labels[i] for i in online]) if online else float("nan")
    picture_car = None if scene is None or scene.car is None else scene.ids[scene.car]
    summary = DemoSummary(
        scenario.name, seconds, len(truth.track_ids()), float(np.mean(errors)), float(agree),
        score.f1, float(np.mean(fde)) if fde else float("nan"), len(fde),
        (scene.tick if scene else round(middle)) * dt, picture_car,
        scene.truth if scene else None,
    )  # fmt: skip
    if picture is not None and scene is not None:
        fig = demo_figure(scene, truth, noisy, tick, road, steps, summary)
        save_figure(fig, picture)
    return summary


def _best_car(
    car_rows: np.ndarray,
    policies: list[str],
    hyps: list[list[Hypothesis]],
    labels: np.ndarray,
    merge_p: np.ndarray,
) -> tuple[int | None, tuple[bool, bool, int, int]]:
    """The car of a frame to zoom on, and its (merging, truly merging, distinct, hypotheses).

    A measured car in CHAMP's merge policy, a true merge first, then the one with the most
    distinct hypotheses, then the most hypotheses, then the most certain merge; None if no
    measured car is merging.
    """
    best: int | None = None
    rank: tuple[bool, int, int, float] | None = None
    for i, row in enumerate(car_rows.tolist()):
        if row < 0 or policies[i] != "merge":
            continue
        r = (
            str(labels[row]) == "merge",
            distinct_hypotheses(hyps[i]),
            len(hyps[i]),
            float(np.nan_to_num(merge_p[i])),
        )
        if rank is None or r > rank:
            best, rank = i, r
    if rank is None:
        return None, (False, False, 0, 0)
    return best, (True, rank[0], rank[1], rank[2])


def demo_figure(scene, truth, noisy, tick, road, steps, summary) -> Figure:  # type: ignore[no-untyped-def]
    """The picture of ``scene``: the whole roundabout, and a zoom on its merging car."""
    k = scene.tick
    zoom = scene.car is not None
    fig = new_figure(15.0, 7.6) if zoom else new_figure(8.0)
    ax = fig.add_subplot(1, 2, 1) if zoom else fig.add_subplot()
    span = 2.6 * road.ring_radius + 12.0
    ax.set_xlim(road.centre[0] - span, road.centre[0] + span)
    ax.set_ylim(road.centre[1] - span, road.centre[1] + span)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    time = f"t = {summary.picture_time:.1f} s"
    ax.set_title(f"{summary.scenario}: the prediction stack at {time}")
    recent = (tick > k - 20) & (tick <= k)
    if zoom:
        az = fig.add_subplot(1, 2, 2)
        i = scene.car
        future = _future_rows(truth, tick, scene.ids[i], k, steps)
        centre, half = _zoom_window(scene, noisy, recent, truth, future)
        az.set_xlim(centre[0] - half, centre[0] + half)
        az.set_ylim(centre[1] - half, centre[1] + half)
        az.set_aspect("equal")
        az.set_xlabel("x [m]")
        az.set_ylabel("y [m]")
        truly = "truly merging" if scene.truth == "merge" else f"truly {scene.truth}"
        az.set_title(
            f"zoom on car {scene.ids[i]}: CHAMP says merge ({truly}), 3 s forecasts", fontsize=11
        )
    fig.tight_layout()  # settle the axes before lanes are drawn to scale
    draw_map(ax, road, centrelines=False)
    _draw_cars(ax, scene, noisy, recent, lw=1.2)
    handles = [
        Line2D([], [], ls="", marker=".", ms=5, color=MEASUREMENT_COLOUR,
               label="measurements (last 2 s)"),
        Line2D([], [], ls="", marker="o", ms=5, color=POLICY_COLOURS["lane_keep"],
               label="estimate, CHAMP: lane keep"),
        Line2D([], [], ls="", marker="o", ms=5, color=POLICY_COLOURS["merge"],
               label="estimate, CHAMP: merge"),
        ellipse_handle("95% position ellipse (too small here: see the zoom)"),
        Line2D([], [], color=FORECAST_COLOUR, lw=2,
               label="3 s forecast hypotheses (width: probability)"),
        ring_centre_handle(),
    ]  # fmt: skip
    if zoom:
        corner = (float(centre[0] - half), float(centre[1] - half))
        ax.add_patch(Rectangle(corner, 2 * half, 2 * half, fill=False, ls="--",
                               color="0.2", lw=1.0, zorder=6))  # fmt: skip
        handles.append(Rectangle((0, 0), 1, 1, fill=False, ls="--", color="0.2",
                                 label="zoomed at right"))  # fmt: skip
        draw_map(az, road, centrelines=False)
        _draw_zoom(az, scene, truth, noisy, tick, recent, steps)
    ax.legend(handles=handles, loc="lower left", fontsize=8, framealpha=0.9,
              handler_map=ELLIPSE_LEGEND)  # fmt: skip
    return fig


def _draw_cars(ax: Axes, scene: _Scene, noisy: Tracks, recent: np.ndarray, lw: float) -> None:
    ax.plot(noisy.x[recent], noisy.y[recent], ".", ms=2.5, color=MEASUREMENT_COLOUR, zorder=3)
    for i in range(len(scene.ids)):
        colour = POLICY_COLOURS[scene.policies[i]]
        ax.add_patch(covariance_ellipse(scene.x[i, :2], scene.P[i, :2, :2], colour, lw=lw))
        ax.plot(*scene.x[i, :2], "o", ms=4, color=colour, zorder=5)
        for h in scene.hyps[i]:
            ax.plot(h.mean[:, 0], h.mean[:, 1], color=FORECAST_COLOUR, zorder=4,
                    alpha=0.25 + 0.75 * h.probability, lw=0.6 + 2.4 * h.probability)  # fmt: skip


def _zoom_window(
    scene: _Scene, noisy: Tracks, recent: np.ndarray, truth: Tracks, future: list[int]
) -> tuple[np.ndarray, float]:
    """Centre and half width (m) of a square around the zoomed car, its past and futures."""
    i = scene.car
    assert i is not None
    mine = recent & (noisy.track_id == scene.ids[i])
    pts = [np.column_stack([noisy.x[mine], noisy.y[mine]]), scene.x[i : i + 1, :2]]
    pts.append(np.column_stack([truth.x[future], truth.y[future]]))
    pts += [h.mean for h in scene.hyps[i]]  # the forecasts' means (not their ellipses)
    allpts = np.vstack(pts)
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    return (lo + hi) / 2, max(float(np.max(hi - lo)) / 2 + 4.0, 10.0)


def _draw_zoom(az, scene, truth, noisy, tick, recent, steps) -> None:  # type: ignore[no-untyped-def]
    """The zoomed car in full: its measurements, estimate, ellipse, each hypothesis."""
    i = scene.car
    car = scene.ids[i]
    mine = recent & (noisy.track_id == car)
    others = recent & ~mine
    az.plot(noisy.x[others], noisy.y[others], ".", ms=3, color="#b5c9e6", zorder=3,
            label="other cars' measurements (2 s)")  # fmt: skip
    for j in range(len(scene.ids)):  # the other cars, as in the overview
        if j == i:
            continue
        colour = POLICY_COLOURS[scene.policies[j]]
        az.add_patch(covariance_ellipse(scene.x[j, :2], scene.P[j, :2, :2], colour, lw=1.0))
        az.plot(*scene.x[j, :2], "o", ms=4, color=colour, zorder=8)
        for h in scene.hyps[j]:
            az.plot(h.mean[:, 0], h.mean[:, 1], color=FORECAST_COLOUR, zorder=4,
                    alpha=0.15 + 0.5 * h.probability, lw=0.6 + 1.5 * h.probability)  # fmt: skip
    az.plot(noisy.x[mine], noisy.y[mine], ".", ms=6, color=MEASUREMENT_COLOUR, zorder=6,
            label="its measurements (last 2 s)")  # fmt: skip
    hyps = sorted(scene.hyps[i], key=lambda h: -h.probability)
    ends: dict[int, list[str]] = {}  # index of a distinct 3 s end -> the labels ending there
    for n, h in enumerate(hyps):  # the likeliest widest, beneath: shared stretches show all
        colour = HYPOTHESIS_COLOURS[n % len(HYPOTHESIS_COLOURS)]
        text = f"{h.name.replace('_', ' ')}: p={h.probability:.2f}"
        az.plot(h.mean[:, 0], h.mean[:, 1], color=colour, lw=1.5 + 1.6 * (len(hyps) - n),
                zorder=7, solid_capstyle="butt", label=f"forecast {text}")  # fmt: skip
        near = [m for m in ends if np.hypot(*(h.mean[-1] - hyps[m].mean[-1])) < 2.0]
        ends.setdefault(near[0] if near else n, []).append(text)
    for m, texts in ends.items():
        box = {"boxstyle": "round", "fc": "white", "ec": "0.6", "alpha": 0.85}
        az.annotate("\n".join(texts), hyps[m].mean[-1], xytext=(18, -18), fontsize=8,
                    textcoords="offset points", va="top", zorder=11, bbox=box,
                    arrowprops={"arrowstyle": "-", "color": "0.3", "lw": 0.8})  # fmt: skip
    future = _future_rows(truth, tick, car, scene.tick, steps)
    now = _row(truth, tick, car, scene.tick)
    if future:
        az.plot(truth.x[future], truth.y[future], "--", color="k", lw=1.2, zorder=8,
                label="true future (3 s)")  # fmt: skip
    if now is not None:
        az.plot(truth.x[now], truth.y[now], "x", color="k", ms=8, mew=1.5, zorder=9,
                label="true position now")  # fmt: skip
    colour = POLICY_COLOURS[scene.policies[i]]
    az.add_patch(covariance_ellipse(scene.x[i, :2], scene.P[i, :2, :2], colour, lw=2.0))
    az.plot(*scene.x[i, :2], "o", ms=6, color=colour, zorder=10,
            label="its estimate, CHAMP: merge")  # fmt: skip
    handles, labels = az.get_legend_handles_labels()
    handles.insert(2, ellipse_handle("95% position ellipse of its estimate", colour))
    labels.insert(2, "95% position ellipse of its estimate")
    handles.append(Line2D([], [], ls="", marker="o", ms=4, color="0.5"))
    labels.append("other cars: estimate, ellipse (CHAMP's colour), forecasts")
    az.legend(handles, labels, loc="best", fontsize=8, framealpha=0.9, handler_map=ELLIPSE_LEGEND)


def _future_rows(truth: Tracks, tick: np.ndarray, car: str, k: int, steps: int) -> list[int]:
    """The rows of ``car`` at ticks ``k + 1 .. k + steps`` (its true future)."""
    return np.flatnonzero((truth.track_id == car) & (tick > k) & (tick <= k + steps)).tolist()


def _row(truth: Tracks, tick: np.ndarray, car: str, k: int) -> int | None:
    hit = np.flatnonzero((tick == k) & (truth.track_id == car))
    return int(hit[0]) if len(hit) else None
