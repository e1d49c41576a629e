"""Evaluate exit intent: leave-or-stay predicted 1 s before each exit junction.

Trains :class:`predictor.exit_intent.ExitIntentModel` on two scenarios and tests it on a
third it has not seen (default: train on ``three-arm`` and ``two-lane``, test on
``paper``). Cars are observed with the paper's measurement noise (eq. 14) through the
causal tracker (IMM of CTRV UKFs), so the features are what a real ego car would have.
Prints the accuracy of ``P(leave) > 0.5`` for the full model, the geometric prior alone,
the motion evidence alone, and always answering the more common outcome; then, for each
``--compliance``, the full model with SUMO's turn indicators sensed at that driver
compliance (:class:`~predictor.indicators.IndicatorModel`'s detection defaults). Usage::

    python scripts/evaluate_exit_intent.py [--test paper] [--train three-arm two-lane]
"""

from __future__ import annotations

import argparse

import numpy as np

from predictor.estimation import run_filter
from predictor.exit_intent import ExitIntentModel, ExitSample, exit_samples
from predictor.indicators import IndicatorModel
from predictor.roadmap import load_sumo_net
from predictor.tracks import noisify
from roundabout_env.recorder import record
from roundabout_env.scenarios import get_scenario


def samples(
    name: str, seconds: float, seed: int, horizon: float, sensing: IndicatorModel | None = None
) -> list[ExitSample]:
    """Junction approaches of a recording; with ``sensing``, SUMO's indicators sensed so."""
    sc = get_scenario(name)
    road = load_sumo_net(sc.net_file)
    truth = record(sc, seconds, seed=seed, road=road, indicator=sensing is not None)
    keep = np.isin(truth.track_id, [t for t, i in truth.groups() if len(i) >= 8])
    truth = truth.select(keep)
    noisy = noisify(truth, 0.5, 0.5, rng=np.random.default_rng(seed), indicator_model=sensing)
    est = run_filter(noisy)
    return exit_samples(noisy, road, est.x, horizon, lanes=truth.lane_id,
                        indicator_model=sensing)  # fmt: skip


def accuracy(p: np.ndarray, y: np.ndarray) -> float:
    return float(np.mean((p > 0.5) == y))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", nargs="+", default=["three-arm", "two-lane"])
    ap.add_argument("--test", default="paper")
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--horizon", type=float, default=1.0, help="s before the junction")
    ap.add_argument(
        "--compliance",
        type=float,
        nargs="*",
        default=[0.5, 1.0],
        help="driver compliances to test with indicators (default 0.5 1)",
    )
    args = ap.parse_args()
    train = [s for name in args.train for s in samples(name, args.seconds, 2, args.horizon)]
    test = samples(args.test, args.seconds, 1, args.horizon)
    model = ExitIntentModel().fit(train)
    y = np.array([bool(s.left) for s in test])
    full = model.predict_proba(test)
    motion = model.predict_proba(test, use_prior=False)
    prior = np.array([s.prior for s in test])
    majority = float(max(np.mean(y), 1 - np.mean(y)))
    print(
        f"trained on {', '.join(args.train)} ({len(train)} junction approaches); tested on "
        f"{args.test} ({len(test)}: {int(y.sum())} left, {int((~y).sum())} stayed), "
        f"{args.horizon:g} s before the junction, paper noise through the causal UKF"
    )
    names = ("acceleration m/s^2", "speed ratio", "lateral m")
    means = [
        f"{f} {model.means_[0, i]:.2f} / {model.means_[1, i]:.2f}" for i, f in enumerate(names)
    ]
    print("feature means (stay / leave): " + "; ".join(means))
    print(
        f"accuracy: prior + motion {accuracy(full, y):.3f} | prior only {accuracy(prior, y):.3f}"
        f" | motion only {accuracy(motion, y):.3f} | always the commoner outcome {majority:.3f}"
    )
    for compliance in args.compliance:
        sensing = IndicatorModel(compliance=compliance)
        seen = samples(args.test, args.seconds, 1, args.horizon, sensing)
        y_seen = np.array([bool(s.left) for s in seen])
        print(f"with SUMO's indicators sensed at compliance {compliance:g} (miss "
              f"{sensing.miss_rate:g}, false {sensing.false_rate:g} per frame): prior + motion "
              f"+ indicator {accuracy(model.predict_proba(seen), y_seen):.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
