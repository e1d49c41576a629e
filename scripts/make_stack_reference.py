"""Write the reference outputs of the prediction stack on short recordings (a test fixture).

For each shipped scenario (paper, two-lane, three-arm): 60 s of medium traffic (seed 5),
the paper's measurement noise (0.5 m, 0.5 rad, seed 5), and the stack run causally on the
measurements of t = 20-40 s, frame by frame as a car would: the map-aided IMM tracker,
online CHAMP per car on the estimates, the route context (entry arm, exits passed) from
the lanes matched so far, and 3 s forecasts of every car every 2 s. Saved per scenario:
the input measurements, every frame's estimates (state, covariance, mode probabilities),
CHAMP's current policy and posterior, each finished or final track's MAP segments, and
the forecasts (hypothesis names, probabilities, means, covariances). Also the outputs of
the command line's causal paths on the same measurements (tracks of at least 8 rows):
``segment --causal --online`` (``segment_tracks(source="causal", online=True)``) and
``forecast`` (``forecast_table``, every 1 s).

The file ``tests/data/stack_reference.npz`` was written by this script with the code of
the commit before the batched stack (``PredictionStack``) replaced the per-car loop, so that
``tests/test_stack.py`` checks the new stack against the old code's answers. The loop
here uses the per-car API (``Tracker``, ``OnlineChamp``, ``Forecaster``) on purpose: it
is the reference. Rerun it only to record an intended change of answers, and say so.

One edit since: when the arms came to be numbered from the ring nodes, counter-clockwise
from west (issue 12), the two-lane net's arms were renumbered (old k is new (k + 1) mod
4; paper and three-arm kept theirs). Its arm numbers in the file were mapped the same
way: ``ctx_entry``, the ``exit k`` names of ``fc_name`` and ``cli_fc_name``, and each
car's forecast rows re-ordered as the forecaster lists ties (exit arms by number), so
``fc_*`` and ``ctx_*`` rows moved together. Every value is still the old code's, and the
measurements are those of the recording made with the old two-lane route files (whose
flows were named and ordered by the old numbers; a new recording would differ).

Usage::

    python scripts/make_stack_reference.py [--out tests/data/stack_reference.npz]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from predictor.champ import OnlineChamp, merge_probability
from predictor.exit_intent import exits_passed
from predictor.forecast import CarContext, Forecaster, forecast_table
from predictor.policies import ESTIMATE_RESIDUALS, POLICY_NAMES, PolicyLibrary
from predictor.roadmap import RoadMap, load_sumo_net
from predictor.segmentation import segment_tracks
from predictor.tracker import Tracker
from predictor.tracks import Tracks, noisify
from roundabout_env.recorder import record
from roundabout_env.scenarios import get_scenario

SCENARIOS = ("paper", "two-lane", "three-arm")
WINDOW = (20.0, 40.0)  # s of the recording fed to the stack
FORECAST_EVERY = 20  # frames (2 s at 10 Hz)


def reference(name: str) -> dict[str, np.ndarray]:
    """Run the per-car reference loop on one scenario; arrays keyed by field name."""
    scenario = get_scenario(name)
    road = load_sumo_net(scenario.net_file)
    truth = record(scenario, 60.0, 5, road=road)
    noisy = noisify(truth, 0.5, 0.5, rng=np.random.default_rng(5))
    keep = (noisy.time >= WINDOW[0] - 1e-9) & (noisy.time < WINDOW[1] - 1e-9)
    tracks = noisy.select(np.flatnonzero(keep))
    dt = tracks.time_step()
    tick = np.rint(tracks.time / dt).astype(int)
    tracker = Tracker(dt, road=road)
    library = PolicyLibrary(road, ESTIMATE_RESIDUALS)
    forecaster = Forecaster(road)
    max_angle = forecaster.params.max_angle
    champ: dict[str, OnlineChamp] = {}
    kinds: dict[str, list[str]] = {}
    entry: dict[str, int | None] = {}
    out: dict[str, list[object]] = {k: [] for k in (
        "frame", "id", "x", "P", "mu", "policy", "posterior",
        "seg_id", "seg_start", "seg_end", "seg_policy",
        "fc_frame", "fc_id", "fc_name", "fc_prob", "fc_mean", "fc_cov",
        "ctx_entry", "ctx_passed", "ctx_merge",
    )}  # fmt: skip

    def close(car: str) -> None:
        for seg in champ.pop(car).segments():
            out["seg_id"].append(car)
            out["seg_start"].append(seg.start)
            out["seg_end"].append(seg.end)
            out["seg_policy"].append(POLICY_NAMES.index(seg.policy))
        kinds.pop(car, None)
        entry.pop(car, None)

    frames = range(int(tick.min()), int(tick.max()) + 1)
    for f, k in enumerate(frames):
        rows = np.flatnonzero(tick == k)
        z = np.column_stack([tracks.x[rows], tracks.y[rows], tracks.heading[rows]])
        est = tracker.step(k * dt, [str(t) for t in tracks.track_id[rows]], z)
        for gone in [c for c in champ if c not in est.ids]:
            close(gone)
        lane_ids, _, _ = road.nearest_lane(est.x[:, :2], est.x[:, 2], max_angle)
        contexts = []
        for i, car in enumerate(est.ids):
            online = champ.get(car)
            if online is None:
                online = champ[car] = OnlineChamp(library, dt)
            policy, p = online.update(est.x[i, :2], float(est.x[i, 2]), float(est.x[i, 3]))
            lane = road.lane(lane_ids[i])
            kinds.setdefault(car, []).append(lane.kind)
            if entry.get(car) is None and lane.kind == "approach":
                entry[car] = lane.arm
            contexts.append(
                CarContext(entry.get(car), exits_passed(kinds[car]), merge_probability(policy, p))
            )
            out["frame"].append(f)
            out["id"].append(car)
            out["x"].append(est.x[i])
            out["P"].append(est.P[i])
            out["mu"].append(est.mode_probabilities[i])
            out["policy"].append(POLICY_NAMES.index(policy))
            out["posterior"].append(p)
        if f % FORECAST_EVERY == 0 and est.ids:
            hyps = forecaster.forecast(est.x, est.P, contexts)
            for car, ctx, car_hyps in zip(est.ids, contexts, hyps, strict=True):
                for h in car_hyps:
                    out["fc_frame"].append(f)
                    out["fc_id"].append(car)
                    out["fc_name"].append(h.name)
                    out["fc_prob"].append(h.probability)
                    out["fc_mean"].append(h.mean)
                    out["fc_cov"].append(h.cov)
                    out["ctx_entry"].append(-1 if ctx.entry_arm is None else ctx.entry_arm)
                    out["ctx_passed"].append(ctx.exits_passed)
                    out["ctx_merge"].append(ctx.merge_probability)
    for car in list(champ):
        close(car)
    arrays = _cli_reference(tracks, road)
    arrays |= {
        "meas_id": np.array([str(t) for t in tracks.track_id]),
        "meas_time": tracks.time,
        "meas_z": np.column_stack([tracks.x, tracks.y, tracks.heading]),
        "dt": np.array(dt),
    }
    for key, vals in out.items():
        arrays[key] = np.array(vals)
    return {f"{name}/{k}": v for k, v in arrays.items()}


def _cli_reference(tracks: Tracks, road: RoadMap) -> dict[str, np.ndarray]:
    """The causal ``segment`` and ``forecast`` commands' outputs on ``tracks``."""
    groups = tracks.groups()
    long = np.concatenate([idx for _, idx in groups if len(idx) >= 8])
    cli = tracks.select(np.sort(long))
    seg = segment_tracks(cli, road, source="causal", online=True)
    rows = forecast_table(cli, road, every=1.0)
    return {
        "cli_rows": np.sort(long),
        "cli_policy": np.array([POLICY_NAMES.index(p) for p in seg.policy]),
        "cli_changepoint": seg.column("changepoint"),
        "cli_online_policy": np.array([POLICY_NAMES.index(p) for p in seg.column("online_policy")]),
        "cli_online_probability": seg.column("online_probability"),
        "cli_fc_track": np.array([r.track_id for r in rows]),
        "cli_fc_t0": np.array([r.t0 for r in rows]),
        "cli_fc_name": np.array([r.hypothesis for r in rows]),
        "cli_fc_prob": np.array([r.probability for r in rows]),
        "cli_fc_xy": np.array([(r.time, r.x, r.y, r.std_x, r.std_y, r.cov_xy) for r in rows]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="tests/data/stack_reference.npz")
    args = ap.parse_args()
    data: dict[str, np.ndarray] = {}
    for name in SCENARIOS:
        data.update(reference(name))
        rows = len(data[f"{name}/frame"])
        fcs = len(data[f"{name}/fc_frame"])
        cli = len(data[f"{name}/cli_fc_t0"])
        print(f"{name}: {rows} estimate rows, {fcs} forecast hypotheses, {cli} CLI forecast rows")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **data)
    print(f"-> {args.out} ({Path(args.out).stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
