"""Evaluate trajectory forecasts against SUMO ground truth (issue: forecasting).

Records a scenario (with SUMO's turn indicators), adds the paper's measurement noise,
runs the prediction stack (``PredictionStack.frames``: the causal map-aided tracker,
online CHAMP and each car's route context, entry arm and exits passed, from the lanes its
estimates matched so far) over the complete passages, and every ``--every`` seconds
forecasts each car ``--horizon`` seconds ahead, with every car of the frame as the scene,
with four models: constant velocity (``cv``), the UKF state rolled forward without the
map (``ctrv``), the forecaster before the interaction-aware model
(``policy``: :data:`~predictor.forecast.PREVIOUS_MODEL`, each car alone) and the
interaction-aware forecaster (``interaction``, the default ``ForecastParams``; ``--set``
changes its parameters). This runs under each ``--compliance`` condition: ``none`` (no
indicators: all four models), and each driver compliance given (the indicators sensed
with :class:`~predictor.indicators.IndicatorModel`'s detection defaults: ``cv`` and
``interaction``).
Prints, overall and by where the car is at t0 (approach, ring, exit, or on a junction
connection):

- ADE and FDE at 1, 2 and 3 s of the most likely hypothesis, its final error along the
  true heading (mean absolute, and the mean signed ``bias``: + ahead) and across it, and
  minADE/minFDE over the hypotheses;
- the miss rate (INTERACTION's definition: at the final time, lateral error above 1 m or
  longitudinal error above 1 m at low speed, rising linearly to 2 m at 11 m/s, in the
  true car's frame);
- on a ring lane within 2 s of the next exit's junction, how often the most likely
  hypothesis names the way the car actually went (leaves at that exit, or stays on);
- calibration: the share of true future positions inside the 95% ellipse of the
  hypothesis that followed the true route (the closest at the final time);
- each model's forecast cost per car, and FDE at the horizon over constant velocity's.

Usage::

    python scripts/evaluate_forecast.py [--scenario paper|three-arm|two-lane|big-five-arm|mini]
        [--seconds 600] [--every 1] [--compliance none,0.5,1] [--set NAME=VALUE ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from predictor.forecast import PREVIOUS_MODEL, Forecaster, ForecastParams, Hypothesis
from predictor.indicators import IndicatorModel
from predictor.roadmap import load_sumo_net
from predictor.stack import PredictionStack
from predictor.tracks import Tracks, noisify
from roundabout_env.recorder import complete_passages, record
from roundabout_env.scenarios import Scenario, get_scenario
from roundabout_env.scenarios.build import build_scenario

UNSEEN_NAMES = ("big-five-arm", "mini")

ZONES = {"approach": "approach", "ring": "ring", "ring_connection": "ring", "exit": "exit",
         "entry_connection": "junction", "exit_connection": "junction"}  # fmt: skip


def miss(pred: np.ndarray, true: np.ndarray, heading: float, speed: float) -> bool:
    d = pred - true
    lon = abs(d[0] * np.cos(heading) + d[1] * np.sin(heading))
    lat = abs(-d[0] * np.sin(heading) + d[1] * np.cos(heading))
    lon_thr = 1.0 + (np.clip(speed, 1.4, 11.0) - 1.4) / (11.0 - 1.4)
    return bool(lat > 1.0 or lon > lon_thr)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--scenario",
        default="paper",
        help="a shipped scenario, or big-five-arm / mini: the roundabouts of "
        "scripts/evaluate_generalisation.py, built here (never tuned on)",
    )
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--horizon", type=float, default=3.0)
    ap.add_argument("--every", type=float, default=1.0)
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a ForecastParams field of the interaction-aware model (repeatable)",
    )
    ap.add_argument(
        "--models",
        default="cv,ctrv,policy,interaction",
        help="comma-separated models to score (default: all four)",
    )
    ap.add_argument(
        "--no-lengths",
        action="store_true",
        help="do not tell the stack the cars' lengths (SUMO's; default: told)",
    )
    ap.add_argument(
        "--compliance",
        default="none,0.5,1",
        help="sensing conditions, comma-separated: none (no indicators) or a "
        "driver compliance with the default detection model (default: none,0.5,1)",
    )
    args = ap.parse_args()
    overrides: dict[str, float] = {}
    for item in args.set:
        name, _, value = item.partition("=")
        if name not in ForecastParams.__dataclass_fields__ or not value:
            ap.error(f"--set {item!r}: expected a ForecastParams field NAME=VALUE")
        try:
            overrides[name] = float(value)
        except ValueError:
            ap.error(f"--set {item!r}: {value!r} is not a number")
    names = args.models.split(",")
    known = ("cv", "ctrv", "policy", "interaction")
    if "cv" not in names or any(m not in known for m in names):
        ap.error(f"--models: a comma-separated subset of {', '.join(known)} with cv")
    if args.scenario in UNSEEN_NAMES:  # built here, as evaluate_generalisation builds it
        from evaluate_generalisation import UNSEEN  # this folder is on sys.path

        spec = next(u for u in UNSEEN if u.name == args.scenario)
        folder = Path(tempfile.mkdtemp(prefix=f"roundabout-{spec.name}-"))
        build_scenario(spec, folder)
        sc = Scenario.from_net(
            folder / f"{spec.name}.net.xml", folder / f"{spec.name}.medium.rou.xml"
        )
    else:
        sc = get_scenario(args.scenario)
    road = load_sumo_net(sc.net_file)
    truth = record(sc, args.seconds, seed=args.seed, road=road, indicator=True, front=True)
    if args.no_lengths:  # the forecaster assumes ForecastParams.vehicle_length for every car
        truth = dataclasses.replace(truth, extra={})
    ids = complete_passages(truth, road, args.seconds)
    if len(ids) == 0:
        ap.error(f"--seconds {args.seconds:g}: no car made a complete passage in that time; "
                 "record longer (60 s or more)")  # fmt: skip
    truth = truth.select(np.isin(truth.track_id, ids))
    dt = truth.time_step()
    groups = dict(truth.groups())
    params = ForecastParams(horizon=args.horizon)
    h = params.steps
    every = max(1, round(args.every / dt))
    marks = [round(s / dt) - 1 for s in (1.0, 2.0, 3.0) if s <= args.horizon + 1e-9]
    # the stack, causally over the noisy table: map-aided tracker, online CHAMP and the
    # route context (entry arm, exits passed from the lanes matched so far)
    every_model = {
        "cv": lambda: Forecaster(road, params, "cv"),
        "ctrv": lambda: Forecaster(road, params, "ctrv"),
        "policy": lambda: Forecaster(road, replace(PREVIOUS_MODEL, horizon=args.horizon)),
        "interaction": lambda: Forecaster(road, replace(params, **overrides)),
    }
    models = {m: every_model[m]() for m in names}
    pos = np.empty(len(truth), dtype=np.intp)
    size = np.empty(len(truth), dtype=np.intp)
    for _, idx in truth.groups():
        pos[idx], size[idx] = np.arange(len(idx)), len(idx)

    def noisy_of(model: IndicatorModel | None) -> Tracks:
        """The paper's noise on the recording, and the indicators as ``model`` senses them."""
        rng = np.random.default_rng(args.seed)
        if model is None:
            return dataclasses.replace(noisify(truth, 0.5, 0.5, rng=rng), indicator=None)
        return noisify(truth, 0.5, 0.5, rng=rng, indicator_model=model)

    def score(noisy: Tracks, models: dict[str, Forecaster], sensing: IndicatorModel | None,
              label: str) -> None:  # fmt: skip
        stack = PredictionStack(road, dt, forecast_params=params, indicator_model=sensing)
        cases: list[tuple[str, int]] = []  # (track, k) forecast origins
        hyps: dict[str, list[list[Hypothesis]]] = {m: [] for m in models}
        elapsed = dict.fromkeys(models, 0.0)
        for step in stack.frames(noisy):
            f, rows = step.frame, step.car_rows
            k = np.where(rows >= 0, pos[rows], -1)
            sel = np.flatnonzero((k >= 8) & (k < size[rows] - h) & ((k - 8) % every == 0))
            if sel.size == 0:
                continue
            cases += [(f.ids[i], int(k[i])) for i in sel]
            ctx = f.contexts()
            for name, fc in models.items():
                t0 = time.perf_counter()
                # every car of the frame is traffic to the others; forecasts of ``sel``
                hyps[name] += fc.forecast(f.x, f.P, ctx, match=(f.lane, f.along), targets=sel)
                elapsed[name] += time.perf_counter() - t0
        print(f"\n#### {args.scenario}, {args.seconds:g} s: {len(ids)} passages, {len(cases)} "
              f"forecasts of {args.horizon:g} s from the causal map-aided UKF (paper noise), "
              f"{label}")  # fmt: skip
        fde: dict[str, float] = {}
        for model in models:
            stats: dict[str, dict[str, list[float]]] = {}
            choice, inside = [], []
            for (t, k), hy in zip(cases, hyps[model], strict=True):
                idx = groups[t]
                fut = np.column_stack(
                    [truth.x[idx[k + 1 : k + 1 + h]], truth.y[idx[k + 1 : k + 1 + h]]]
                )
                zone = ZONES.get(road.lane(str(truth.lane_id[idx[k]])).kind, "other")
                best = hy[0]
                err = np.hypot(*(best.mean - fut).T)
                errs = [np.hypot(*(x.mean - fut).T) for x in hy]
                last = idx[k + h]
                head = truth.heading[idx[k + 1 : k + 1 + h]]
                d = best.mean - fut
                along = d[:, 0] * np.cos(head) + d[:, 1] * np.sin(head)  # + ahead of the truth
                across = -d[:, 0] * np.sin(head) + d[:, 1] * np.cos(head)
                rec = {f"ADE{(m + 1) * dt:g}s": float(err[: m + 1].mean()) for m in marks}
                rec |= {f"FDE{(m + 1) * dt:g}s": float(err[m]) for m in marks}
                rec["along"] = float(abs(along[-1]))
                rec["bias"] = float(along[-1])
                rec["across"] = float(abs(across[-1]))
                rec["minADE"] = float(min(e.mean() for e in errs))
                rec["minFDE"] = float(min(e[-1] for e in errs))
                rec["miss"] = float(
                    miss(best.mean[-1], fut[-1], truth.heading[last], truth.speed[last])
                )
                for z in ("all", zone):
                    for key, val in rec.items():
                        stats.setdefault(z, {}).setdefault(key, []).append(val)
                if model in ("policy", "interaction"):
                    closest = min(hy, key=lambda x: float(np.hypot(*(x.mean[-1] - fut[-1]))))
                    dd = fut - closest.mean
                    md = np.einsum(
                        "hi,hi->h", dd, np.linalg.solve(closest.cov, dd[..., None])[..., 0]
                    )
                    inside.append(float(np.mean(md < 5.991)))
                    lane = road.lane(str(truth.lane_id[idx[k]]))
                    if lane.kind == "ring" and len(hy) > 1:
                        # the car reaches the next junction (its next exit) within 2 s
                        soon = [
                            road.lane(str(truth.lane_id[j])) for j in idx[k : k + round(2.0 / dt)]
                        ]
                        near_exit = any(
                            x.kind in ("exit_connection", "ring_connection") for x in soon
                        )
                        rest = [road.lane(str(truth.lane_id[j])) for j in idx[k:]]
                        taken = next(x.arm for x in rest if x.kind == "exit_connection")
                        leave = next(x for x in hy if x.exit_arm is not None)
                        if near_exit:
                            said_leave = best is leave
                            choice.append(float(said_leave == (leave.exit_arm == taken)))
            print(f"\n== {model}  ({elapsed[model] / len(cases) * 1e3:.3f} ms per car forecast, "
                  "the whole frame as the scene)")  # fmt: skip
            keys = [f"ADE{(m + 1) * dt:g}s" for m in marks] + [
                f"FDE{(m + 1) * dt:g}s" for m in marks
            ]
            keys += ["along", "bias", "across", "minADE", "minFDE", "miss"]
            print(f"{'zone':10s} {'n':>6s} " + " ".join(f"{k:>7s}" for k in keys))
            for zone in ("all", "approach", "junction", "ring", "exit"):
                if zone in stats:
                    s = stats[zone]
                    n = len(s["miss"])
                    print(f"{zone:10s} {n:6d} " + " ".join(f"{np.mean(s[k]):7.2f}" for k in keys))
            fde[model] = float(np.mean(stats["all"][keys[len(marks) * 2 - 1]]))
            if model in ("policy", "interaction"):
                print(f"exit choice on the ring within 2 s of an exit: {np.mean(choice):.3f} "
                      f"({len(choice)} forecasts)")  # fmt: skip
                print(f"calibration: {np.mean(inside):.3f} of true positions inside the 95% region")
        others = [m for m in models if m != "cv"]
        if others:
            print(f"\nFDE at {args.horizon:g} s over constant velocity: "
                  + ", ".join(f"{m} {fde[m] / fde['cv']:.2f}x" for m in others))  # fmt: skip

    for comp in args.compliance.split(","):
        if comp == "none":
            score(noisy_of(None), models, None, "no indicators")
        else:
            model = IndicatorModel(compliance=float(comp))
            chosen = {m: fc for m, fc in models.items() if m in ("cv", "interaction")}
            score(noisy_of(model), chosen, model,
                  f"indicators sensed: compliance {model.compliance:g}, miss "
                  f"{model.miss_rate:g}, false {model.false_rate:g} per frame")  # fmt: skip


if __name__ == "__main__":
    main()
