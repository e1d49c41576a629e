"""Check the prediction stack on roundabouts it was not tuned on.

Builds geometries that are not shipped (a large five-arm ring; a mini roundabout with
buses and motorbikes) with the same generator as the shipped scenarios, records traffic,
and reports, per geometry: complete passages and how many carry the paper's eq. 43 label
sequence; the causal UKF error (plain IMM and map-aided) with the paper's noise; CHAMP's
merge F1 on clean and on causally filtered tracks, and its online agreement. Usage::

    python scripts/evaluate_generalisation.py [--seconds 300] [--seed 3]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from predictor.estimation import run_filter
from predictor.metrics import position_errors
from predictor.roadmap import load_sumo_net
from predictor.segment_metrics import SegmentScore
from predictor.segmentation import segment_tracks
from predictor.tracks import noisify
from roundabout_env.recorder import PASSAGE_SEQUENCE, complete_passages, policy_sequence, record
from roundabout_env.scenarios import Scenario
from roundabout_env.scenarios.build import RoundaboutSpec, VehicleType, build_scenario

UNSEEN = (
    RoundaboutSpec("big-five-arm", "radius 40 m, five uneven arms", radius=40.0,
                   arm_angles=(10.0, 80.0, 150.0, 220.0, 300.0), approach_length=120.0,
                   ring_speed=11.0),
    RoundaboutSpec("mini", "radius 14 m, buses and motorbikes", radius=14.0,
                   arm_angles=(0.0, 100.0, 200.0, 280.0), approach_length=100.0, ring_speed=6.0,
                   junction_radius=3.0,
                   vtypes=(VehicleType("bus", 0.3, 12.0, 2.5, 1.0, 3.0, 20.0),
                           VehicleType("moto", 0.7, 2.2, 0.8, 4.0, 7.0, 40.0))),
)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=300.0)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--tracks", type=int, default=40, help="passages segmented per geometry")
    args = ap.parse_args()
    for spec in UNSEEN:
        folder = Path(tempfile.mkdtemp(prefix=f"roundabout-{spec.name}-"))
        build_scenario(spec, folder)
        sc = Scenario.from_net(
            folder / f"{spec.name}.net.xml", folder / f"{spec.name}.medium.rou.xml"
        )
        road = load_sumo_net(sc.net_file)
        truth = record(sc, args.seconds, seed=args.seed, road=road)
        ids = complete_passages(truth, road, args.seconds)
        groups = dict(truth.groups())
        labelled = sum(policy_sequence(truth.policy[groups[t]]) == PASSAGE_SEQUENCE for t in ids)
        truth = truth.select(np.isin(truth.track_id, ids))
        noisy = noisify(truth, 0.5, 0.5, rng=np.random.default_rng(args.seed))
        xy_true = np.column_stack([truth.x, truth.y])
        errors = {}  # the causal tracker through PredictionStack.frames (run_filter)
        for label, aid in (("UKF (IMM)", None), ("UKF + map", road)):
            est = run_filter(noisy, road=aid)
            _, _, euc = position_errors(est.x[:, :2], xy_true, truth.heading)
            errors[label] = float(euc[est.causal].mean())
        clean, filtered = SegmentScore(), SegmentScore()
        first = np.isin(truth.track_id, ids[: args.tracks])
        for score, table, source in (
            (clean, truth.select(first), "none"),
            (filtered, noisy.select(first), "causal"),
        ):
            seg = segment_tracks(table, road, source=source, online=True)  # type: ignore[arg-type]
            for _, idx in seg.groups():
                score.add(list(seg.column("true_policy")[idx]), list(seg.policy[idx]),
                          list(seg.column("online_policy")[idx]), 0.1)  # fmt: skip
        print(
            f"{spec.name} ({spec.description}): {len(ids)} passages, {labelled} with the eq. 43 "
            f"labels; causal error {errors['UKF (IMM)']:.3f} m, map-aided "
            f"{errors['UKF + map']:.3f} m; CHAMP F1 clean {clean.f1:.3f}, filtered "
            f"{filtered.f1:.3f} (online agreement "
            f"{filtered.online_agree / filtered.online_rows:.3f})"
        )


if __name__ == "__main__":
    main()
