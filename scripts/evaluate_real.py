"""Score the prediction stack on recorded roundabout traffic (INTERACTION DR v1.0).

The data is third-party and never part of the repository: point the script at your own
copy of the dataset, the folder that holds ``maps/`` and ``recorded_trackfiles/``::

    python scripts/evaluate_real.py DATA_DIR [--roundabouts DR_USA_Roundabout_FT,...]
        [--files 1] [--seed 1]

For each roundabout (by default every ``*Roundabout*`` map with recordings) it loads the
lanelet2 map (``maps/NAME.osm_xy``), imports the first ``--files`` recordings with
``roundabout import interaction``'s importer (vehicles only, tracks of at least 4 s), and
scores against the recorded tracks (the dataset's own vehicle centres, already smoothed,
taken as the truth):

- **estimation**: the paper's noise added (0.5 m, 0.5 rad, eq. 14), then the causal
  tracker without the map (plain), with its map aid, and the RTS-smoothed estimates:
  mean position error and speed RMSE (against the dataset's speed, from its vx, vy), m
  and m/s, and the map-aided to plain ratio (the target: at most 1).
- **CHAMP**: merge-segment F1 (``predictor.segment_metrics``) against labels from the
  lanelet topology: a row is ``merge`` while the centre's lane is an entry or exit
  connection, the lanes map-matched along the lane graph
  (:func:`predictor.lanematch.match_route`). On noisy input through the tracker and
  smoother (``roundabout segment``'s default) and on the clean tracks as they are
  (``segment --no-filter``).
- **forecasts**: from 1 s histories (the 11 rows up to t0, t0 every 1 s along each
  track with 3 s of future), noisy through the tracker and clean as they are: FDE at 1,
  2 and 3 s of the most likely hypothesis of the policy forecaster, and of constant
  velocity (``--model cv``) from the same histories, and their ratio.

It prints a table per roundabout (markdown, as in the README).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from predictor.estimation import run_filter
from predictor.forecast import ForecastTable, forecast_table
from predictor.importers import import_interaction
from predictor.lanematch import match_route
from predictor.roadmap import MERGE_KINDS, RoadMap, load_map
from predictor.segment_metrics import SegmentScore
from predictor.segmentation import segment_tracks
from predictor.tracks import Tracks, noisify

HISTORY = 1.0  # s of history behind each forecast
HORIZONS = (1.0, 2.0, 3.0)
MIN_TRACK = 4.0  # s: shorter tracks are left out


def labels(tracks: Tracks, road: RoadMap) -> np.ndarray:
    """``merge`` where the centre's lane is an entry or exit connection.

    The lanes come from :func:`predictor.lanematch.match_route`: each track map-matched
    along a path of the lane graph, so overlapping lanes at a junction do not make the
    label flicker.
    """
    lanes = np.empty(len(tracks), dtype=object)
    for _, idx in tracks.groups():
        xy = np.column_stack([tracks.x[idx], tracks.y[idx]])
        lanes[idx] = match_route(road, xy, tracks.heading[idx])
    kinds = {lid: road.lane(lid).kind for lid in set(lanes)}
    return np.array(["merge" if kinds[lid] in MERGE_KINDS else "lane_keep" for lid in lanes])


def estimation(truth: Tracks, noisy: Tracks, road: RoadMap) -> dict[str, tuple[float, float]]:
    """Mean position error (m) and speed RMSE (m/s) of each filter, causal rows only."""
    out = {}
    for name, est in (
        ("plain", run_filter(noisy)),
        ("map-aided", run_filter(noisy, road=road)),
        ("smoothed", run_filter(noisy, smooth=True)),
    ):
        rows = np.ones(len(truth), dtype=bool) if name == "smoothed" else est.causal
        err = np.hypot(est.x[rows, 0] - truth.x[rows], est.x[rows, 1] - truth.y[rows])
        assert truth.speed is not None
        dv = est.x[rows, 3] - truth.speed[rows]
        out[name] = (float(np.mean(err)), float(np.sqrt(np.mean(dv**2))))
    return out


def champ(truth: Tracks, noisy: Tracks, road: RoadMap, label: np.ndarray) -> dict[str, str]:
    """Merge F1 and timing of CHAMP on noisy (tracker + smoother) and on clean input."""
    dt = truth.time_step()
    out = {}
    for name, table, source in (("noisy", noisy, "smooth"), ("clean", truth, "none")):
        seg = segment_tracks(table, road, source=source, online=True)  # type: ignore[arg-type]
        score = SegmentScore()
        for _, idx in seg.groups():
            score.add(list(label[idx]), list(seg.policy[idx]),
                      list(seg.column("online_policy")[idx]), dt)  # fmt: skip
        out[name] = f"{score.f1:.3f} ({score.matched}/{score.true_segments} true, " \
            f"{score.found_segments} found)"  # fmt: skip
    return out


def windows(truth: Tracks, table: Tracks) -> tuple[Tracks, list[tuple[str, float, np.ndarray]]]:
    """1 s histories of ``table`` where 3 s of truth follow, one after the other, and truths.

    The windows of a track do not overlap (each starts the row after the last one ends,
    every 1 s + one row): every car is in the scene once, at the instant of a forecast
    too. With windows every 1 s, the next window's first row was the same car at the same
    place as the last row of the one forecast, and the interaction-aware forecaster took
    that twin for a leader at a gap of zero and stopped the car (OF, clean: 5.72 m FDE at
    3 s, against 3.59 m for each car alone).
    """
    dt = truth.time_step()
    n_hist = round(HISTORY / dt) + 1
    n_fut = round(HORIZONS[-1] / dt)
    every = n_hist
    rows, names, cases = [], [], []
    for tid, idx in truth.groups():
        for end in range(n_hist - 1, len(idx) - n_fut, every):
            sel = idx[end - n_hist + 1 : end + 1]
            rows.append(sel)
            name = f"{tid}@{end}"
            names += [name] * len(sel)
            fut = idx[end + 1 : end + 1 + n_fut]
            cases.append((name, float(truth.time[idx[end]]),
                          np.column_stack([truth.x[fut], truth.y[fut]])))  # fmt: skip
    sel = np.concatenate(rows)
    speed = None if table.speed is None else table.speed[sel]
    win = Tracks(np.array(names, dtype=object), table.time[sel], table.x[sel], table.y[sel],
                 table.heading[sel], speed=speed)  # fmt: skip
    return win, cases


def fde(
    fc: ForecastTable, cases: list[tuple[str, float, np.ndarray]], dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Most likely hypothesis's errors (cases, horizons) and the least over hypotheses.

    Both in m; the second at the last horizon only, (cases,).
    """
    keys = [(str(a), round(float(b), 6)) for a, b in zip(fc.track_id, fc.t0, strict=True)]
    best: dict[tuple[str, float], tuple[float, str]] = {}
    for i, key in enumerate(keys):
        if key not in best or fc.probability[i] > best[key][0]:
            best[key] = (float(fc.probability[i]), str(fc.hypothesis[i]))
    pos: dict[tuple[str, float], dict[str, dict[float, np.ndarray]]] = {}
    for i, key in enumerate(keys):
        lead = round(float(fc.time[i] - fc.t0[i]), 6)
        hyp = pos.setdefault(key, {}).setdefault(str(fc.hypothesis[i]), {})
        hyp[lead] = np.array([fc.x[i], fc.y[i]])
    out = np.full((len(cases), len(HORIZONS)), np.nan)
    low = np.full(len(cases), np.nan)
    for c, (name, t0, fut) in enumerate(cases):
        key = (name, round(t0, 6))
        if key not in pos:
            continue
        for j, h in enumerate(HORIZONS):
            k = round(h / dt) - 1
            out[c, j] = float(np.hypot(*(pos[key][best[key][1]][round(h, 6)] - fut[k])))
        last = round(HORIZONS[-1], 6)
        low[c] = min(float(np.hypot(*(p[last] - fut[-1]))) for p in pos[key].values())
    return out, low


def forecasts(
    truth: Tracks, noisy: Tracks, road: RoadMap
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """FDE at 1, 2, 3 s (and minFDE at 3 s) of policy and cv from 1 s histories."""
    dt = truth.time_step()
    out = {}
    for name, table, filtered in (("noisy", noisy, True), ("clean", truth, False)):
        win, cases = windows(truth, table)
        every = HISTORY if not filtered else (round(HISTORY / dt) + 1 - 8) * dt
        for model in ("policy", "cv"):
            fc = forecast_table(win, road, every=every, model=model,  # type: ignore[arg-type]
                                filtered=filtered)  # fmt: skip
            out[f"{name} {model}"] = fde(fc, cases, dt)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", help="INTERACTION folder with maps/ and recorded_trackfiles/")
    ap.add_argument("--roundabouts", help="comma-separated names (default: every roundabout)")
    ap.add_argument("--files", type=int, default=1, help="recordings per roundabout")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    data = Path(args.data)
    if not (data / "maps").is_dir() or not (data / "recorded_trackfiles").is_dir():
        print(f"{data}: expected maps/ and recorded_trackfiles/ in it", file=sys.stderr)
        return 2
    found = sorted(p.name for p in (data / "recorded_trackfiles").iterdir())
    names = args.roundabouts.split(",") if args.roundabouts else [
        n for n in found if "Roundabout" in n]  # fmt: skip
    for name in names:
        t_start = time.perf_counter()
        road = load_map(data / "maps" / f"{name}.osm_xy")
        files = sorted((data / "recorded_trackfiles" / name).glob("vehicle_tracks_*.csv"))
        files = files[: args.files]
        truth = import_interaction(files).tracks
        dt = truth.time_step()
        keep = [tid for tid, idx in truth.groups() if len(idx) * dt >= MIN_TRACK]
        truth = truth.select(np.isin(truth.track_id, keep))
        noisy = noisify(truth, 0.5, 0.5, rng=np.random.default_rng(args.seed))
        label = labels(truth, road)
        est = estimation(truth, noisy, road)
        seg = champ(truth, noisy, road, label)
        fc = forecasts(truth, noisy, road)
        print(f"\n### {name} ({len(files)} recording(s): {len(keep)} tracks, {len(truth)} rows; "
              f"scored in {time.perf_counter() - t_start:.0f} s)\n")  # fmt: skip
        print("| estimation (paper noise) | position error, m | speed RMSE, m/s |")
        print("|---|---|---|")
        for k, (e, v) in est.items():
            print(f"| {k} | {e:.3f} | {v:.3f} |")
        ratio = est["map-aided"][0] / est["plain"][0]
        print(f"\nmap-aided / plain position error: {ratio:.3f}\n")
        print("| CHAMP input | merge F1 |")
        print("|---|---|")
        for k, v in seg.items():
            print(f"| {k} | {v} |")
        print("\n| forecast from 1 s history | n | FDE 1 s | FDE 2 s | FDE 3 s | 3 s vs CV "
              "| minFDE 3 s |")  # fmt: skip
        print("|---|---|---|---|---|---|---|")
        for src in ("noisy", "clean"):
            pol, cvs = fc[f"{src} policy"][0], fc[f"{src} cv"][0]
            ok = ~np.isnan(pol).any(axis=1) & ~np.isnan(cvs).any(axis=1)
            for model in ("policy", "cv"):
                err, low = fc[f"{src} {model}"]
                m, cv = np.mean(err[ok], axis=0), np.mean(cvs[ok], axis=0)
                print(f"| {src}, {model} | {int(ok.sum())} | {m[0]:.2f} | {m[1]:.2f} | "
                      f"{m[2]:.2f} | {m[2] / cv[2]:.2f}x | {np.mean(low[ok]):.2f} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
