"""Exit intent (beyond the paper): will a car on the ring leave at the next exit?

This is what an ego car waiting to enter needs most: whether the car coming round the ring
will leave before reaching it. :class:`ExitIntentModel` gives the probability from

- geometry: the arm the car entered from and the exits it has passed. With no U-turns and
  destinations spread over the other arms, a car that has passed ``k`` exits leaves at the
  next with probability ``1 / (n_arms - 1 - k)`` (1 at the last exit before its own arm,
  0 at its own arm);
- evidence: how the car moves in the second before the junction, as naive-Bayes Gaussian
  likelihoods per outcome: its longitudinal acceleration (m/s^2; cars slow down for the
  tighter exit curve), its speed relative to the ring's typical speed, and its lateral
  offset from the ring lane (m, outward positive; cars drift out to exit);
- policy evidence: once the car is within reach of the exit connection, CHAMP's merge
  probability (:meth:`ExitIntentModel.combine`);
- the turn indicator, when the table has one (``exit_samples(indicator_model=...)``):
  its likelihood ratio (:mod:`predictor.indicators`) multiplies the odds.

The likelihoods are fitted (:meth:`ExitIntentModel.fit`, scikit-learn style) on tracks
with ground-truth lanes, e.g. recordings of other scenarios; ``scripts/evaluate_exit_intent.py``
trains on two geometries and tests on a third.

Decision point: the exit's junction is reached when the car's centre enters a junction
lane (``exit_connection`` or ``ring_connection``) of that arm; predictions are made
``horizon`` seconds (default 1 s) before.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from predictor.indicators import RIGHT, IndicatorModel, exit_likelihood_ratio
from predictor.roadmap import RoadMap
from predictor.tracks import Tracks

FloatArray = NDArray[np.float64]
FEATURES = ("acceleration", "speed_ratio", "lateral")


@dataclass(frozen=True)
class ExitSample:
    """One approach of a car to an exit junction.

    Attributes:
        track_id: The car.
        row: Row of the table at the decision time (``horizon`` s before the junction).
        arm: Index of the exit's arm.
        prior: Geometric probability of leaving there.
        features: (3,) acceleration m/s^2, speed ratio, lateral offset m.
        left: Whether the car left there (ground truth, when known).
        indicator_ratio: The turn indicator's likelihood ratio of leaving over staying
            (:func:`~predictor.indicators.exit_likelihood_ratio` of the right-indicator
            readings in the window before the decision time, on the ring); 1 without
            indicators.
    """

    track_id: str
    row: int
    arm: int
    prior: float
    features: FloatArray
    left: bool | None
    indicator_ratio: float = 1.0


def geometric_prior(n_arms: int, entry_arm: int | None, exit_arm: int, passed: int) -> float:
    """P(leave at ``exit_arm``) for a car from ``entry_arm`` that has passed ``passed`` exits."""
    if entry_arm is None:
        return 1.0 / max(n_arms - 1, 1)
    if exit_arm == entry_arm:
        return 0.0  # no U-turns
    remaining = n_arms - 1 - passed
    return 1.0 / remaining if remaining > 0 else 1.0


def exits_passed(kinds: Sequence[str]) -> int:
    """Exits a car has passed on the ring, from the kinds of the lanes it was on, in order.

    Each stretch on a ``ring_connection`` lane is a ring junction the car drove through
    without leaving. Right only where every ring junction has an exit (the shipped
    maps); :func:`exits_passed_on` counts by the map's junctions.
    """
    return sum(1 for a, b in itertools.pairwise(kinds) if b == "ring_connection" and a != b)


def exits_passed_on(road: RoadMap, lane_ids: Sequence[str]) -> int:
    """Exits a car has passed on the ring, from the lanes it was on, in order.

    Each stretch on the ``ring_connection`` lanes of a ring junction that has an exit
    (:meth:`~predictor.roadmap.RoadMap.exit_arm_of_lane`) is an exit passed; ring nodes
    without an exit (an entry-only arm's, or of no arm) are not counted.
    """
    count, prev = 0, None
    for lid in lane_ids:
        lane = road.lane(lid)
        here = lane.node if lane.kind == "ring_connection" else None
        if here is not None and here != prev and road.exit_arm_of_lane(lid) is not None:
            count += 1
        prev = here
    return count


def junction_arm(road: RoadMap, lane_id: str) -> tuple[int | None, str]:
    """Exit arm of a ring junction lane and the lane's kind.

    The arm is the one whose exit branches off at the lane's junction node
    (:meth:`~predictor.roadmap.RoadMap.exit_arm_of_lane`): None for lanes that are no
    ring junction lanes and at ring nodes without an exit.
    """
    lane = road.lane(lane_id)
    return road.exit_arm_of_lane(lane_id), lane.kind


def exit_samples(
    tracks: Tracks,
    road: RoadMap,
    state: FloatArray,
    horizon: float = 1.0,
    lanes: NDArray[np.str_] | None = None,
    indicator_model: IndicatorModel | None = None,
) -> list[ExitSample]:
    """Every approach of every car to an exit junction, with features at the decision time.

    Args:
        tracks: The table (rows of each track in time order); its ``lane_id`` column (or
            ``lanes``) gives the ground truth of where each car was.
        road: The roundabout.
        state: (N, 5) estimated (or clean) states of the rows ``[x, y, theta, v, omega]``.
        horizon: Seconds before the junction at which to predict.
        lanes: Lane ids per row, if not ``tracks.lane_id``.
        indicator_model: How the table's ``indicator`` column was sensed: with it (and
            the column), each sample's ``indicator_ratio`` counts the right indicators
            of the car's rows on the ring in the model's window before the decision.
    """
    lane_ids = lanes if lanes is not None else tracks.lane_id
    if lane_ids is None:
        raise ValueError("exit_samples needs lane ids (the lane_id column) to find the junctions")
    dt = tracks.time_step()
    back = max(1, round(horizon / dt))
    has_exit = [bool(a.exit_edges) for a in road.arms]
    ring_speed = float(
        np.median(state[[road.lane(str(lid)).kind == "ring" for lid in lane_ids], 3])
    )
    out: list[ExitSample] = []
    for tid, idx in tracks.groups():
        entry_arm = None
        passed = 0
        prev_arm = None
        for pos, row in enumerate(idx):
            lane = road.lane(str(lane_ids[row]))
            if lane.kind == "approach" and entry_arm is None:
                entry_arm = lane.arm
            arm, kind = junction_arm(road, str(lane_ids[row]))
            if arm is None:
                prev_arm = None
                continue
            if arm == prev_arm:
                continue
            prev_arm = arm
            gap = round(1.0 / dt)
            d_row = idx[pos - back] if pos >= back + gap else None
            # a sample needs the history before the decision time and the car on the ring
            # then; the junction counts as passed (below) either way
            if d_row is not None and road.lane(str(lane_ids[d_row])).kind in (
                "ring",
                "ring_connection",
            ):
                before = idx[pos - back - gap]
                accel = (state[d_row, 3] - state[before, 3]) / (gap * dt)
                r = float(np.hypot(*(state[d_row, :2] - road.centre)))
                lane_r = road.ring_lane_radii[0]
                feats = np.array([accel, state[d_row, 3] / max(ring_speed, 0.1), r - lane_r])
                # the prior's arm count: the arms a car can leave by, plus its own entry
                # arm (which geometric_prior leaves out); equal to len(road.arms) when
                # every arm has an exit
                n_arms = sum(has_exit) + (entry_arm is not None and not has_exit[entry_arm])
                prior = geometric_prior(n_arms, entry_arm, arm, passed)
                ratio = 1.0
                if indicator_model is not None and tracks.indicator is not None:
                    window = max(1, round(indicator_model.window / dt))
                    rows = idx[max(0, pos - back - window + 1) : pos - back + 1]
                    ring = [road.lane(str(lane_ids[r])).kind in ("ring", "ring_connection")
                            for r in rows]  # fmt: skip
                    on_ring = rows[np.array(ring, dtype=bool)]
                    on = int(np.sum(tracks.indicator[on_ring] == RIGHT))
                    ratio = float(
                        exit_likelihood_ratio(np.array([on]), np.array([len(on_ring)]),
                                              indicator_model)[0]
                    )  # fmt: skip
                out.append(
                    ExitSample(tid, int(d_row), arm, prior, feats, kind == "exit_connection",
                               ratio)
                )  # fmt: skip
            if kind == "ring_connection":
                passed += 1
            else:
                break
    return out


@dataclass
class ExitIntentModel:
    """Naive-Bayes exit intent: geometric prior times Gaussian feature likelihoods.

    Args:
        min_std: Floor of each fitted feature std, for robustness.

    Attributes:
        means_: (2, 3) feature means for stay (row 0) and leave (row 1).
        stds_: (2, 3) feature stds.
    """

    min_std: tuple[float, ...] = (0.2, 0.03, 0.1)
    means_: FloatArray = field(default_factory=lambda: np.zeros((2, 3)))
    stds_: FloatArray = field(default_factory=lambda: np.ones((2, 3)))
    fitted_: bool = False

    def fit(self, samples: list[ExitSample]) -> ExitIntentModel:
        """Fit the per-outcome feature Gaussians from labelled samples; returns self."""
        labels = np.array([s.left for s in samples], dtype=object)
        if not np.any(labels == True) or not np.any(labels == False):  # noqa: E712
            raise ValueError("exit intent needs training samples of cars that left and that stayed")
        x = np.array([s.features for s in samples])
        for k, val in enumerate((False, True)):
            rows = x[labels == val]
            self.means_[k] = rows.mean(axis=0)
            self.stds_[k] = np.maximum(rows.std(axis=0), np.array(self.min_std))
        self.fitted_ = True
        return self

    def predict_proba(self, samples: list[ExitSample], use_prior: bool = True) -> FloatArray:
        """P(leave) per sample (N,): prior, motion likelihoods and the indicator's ratio."""
        if not self.fitted_:
            raise ValueError("ExitIntentModel is not fitted: call fit() first")
        x = np.array([s.features for s in samples]).reshape(-1, 3)
        ll = -0.5 * ((x[:, None, :] - self.means_[None]) / self.stds_[None]) ** 2 - np.log(
            self.stds_[None]
        )
        log_lik = ll.sum(axis=2)  # (N, 2): stay, leave
        prior = np.array([s.prior for s in samples]) if use_prior else np.full(len(samples), 0.5)
        prior = np.clip(prior, 1e-6, 1 - 1e-6)
        logit = np.log(prior) - np.log1p(-prior) + log_lik[:, 1] - log_lik[:, 0]
        logit += np.log([s.indicator_ratio for s in samples])  # 0 without indicators
        out: FloatArray = 1.0 / (1.0 + np.exp(-logit))
        # a certain prior stays certain (the last exit before the car's own arm, or its own arm)
        out = np.where(np.array([s.prior for s in samples]) >= 1.0, 1.0, out) if use_prior else out
        out = np.where(np.array([s.prior for s in samples]) <= 0.0, 0.0, out) if use_prior else out
        return out

    @staticmethod
    def combine(p_leave: float, merge_probability: float, prior_merge: float = 0.5) -> float:
        """Fold CHAMP's merge posterior (near the exit connection) into ``p_leave``.

        CHAMP's posterior assumes ``prior_merge`` for merge; its likelihood ratio replaces
        that prior by ``p_leave``.
        """
        eps = 1e-9
        m = min(max(merge_probability, eps), 1 - eps)
        p = min(max(p_leave, eps), 1 - eps)
        logit = (
            math.log(p / (1 - p))
            + math.log(m / (1 - m))
            - math.log(prior_merge / (1 - prior_merge))
        )
        return 1.0 / (1.0 + math.exp(-logit))
