"""Segment every track of a trajectory table into policies (the ``segment`` command).

:func:`segment_tracks` runs CHAMP (:mod:`predictor.champ`) over each track and returns the
table with a ``policy`` column (the MAP segment's policy on every row) and a
``changepoint`` column (1 on the first row of each segment; neighbouring segments of the
same policy are joined, see :func:`merge_runs`). A ground-truth ``policy``
column in the input is kept, renamed ``true_policy``.

What CHAMP sees, by ``source``:

- ``"smooth"`` (default): the tracker's RTS-smoothed estimates of the raw measurements
  (offline; the best segmentation of recorded data);
- ``"causal"``: the causal (map-aided) tracker's estimates, as an online system has them;
- ``"none"``: the input as it is (clean ground truth, or an ``estimate`` output), with
  its ``speed`` column or, without one, the speed from position differences.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from predictor.champ import ChampParams, Segment, SegmentationError, segment_track
from predictor.estimation import run_filter
from predictor.policies import ESTIMATE_RESIDUALS, PolicyParams
from predictor.roadmap import RoadMap
from predictor.tracker import FilterParams
from predictor.tracks import Tracks

Source = Literal["smooth", "causal", "none"]

#: Residual model of the policies per source (clean data is tighter than estimates).
RESIDUALS: dict[str, PolicyParams] = {
    "none": PolicyParams(),
    "smooth": ESTIMATE_RESIDUALS,
    "causal": ESTIMATE_RESIDUALS,
}


def merge_runs(segments: list[Segment]) -> list[Segment]:
    """Join neighbouring segments of the same policy.

    CHAMP may split one policy's run where its fitted parameters change (a lane-keep
    path rebased onto the ring after a merge, say); the ``changepoint`` column marks
    where the policy changes.
    """
    out: list[Segment] = []
    for seg in segments:
        if out and out[-1].policy == seg.policy:
            out[-1] = Segment(out[-1].start, seg.end, seg.policy)
        else:
            out.append(seg)
    return out


def segment_tracks(
    tracks: Tracks,
    road: RoadMap,
    *,
    source: Source = "smooth",
    champ: ChampParams | None = None,
    policy_params: PolicyParams | None = None,
    filter_params: FilterParams | None = None,
    online: bool = False,
) -> Tracks:
    """Policy and change points of every row of ``tracks`` (see the module docstring).

    Args:
        tracks: Measurements (or clean tracks with ``source="none"``).
        road: The roundabout.
        source: What CHAMP segments: smoothed or causal estimates, or the input.
        champ: Segment-length prior and pruning.
        policy_params: Residual model and controller (default per ``source``).
        filter_params: Tracker settings when filtering.
        online: Also add ``online_policy`` and ``online_probability`` columns: the
            policy CHAMP reported at each row from the rows up to it, and its probability.

    Raises:
        SegmentationError: a track too short, or an unknown source.
    """
    if source not in RESIDUALS:
        raise SegmentationError(f"unknown source {source!r}; use smooth, causal or none")
    dt = tracks.time_step()
    if source == "none":
        xy = np.column_stack([tracks.x, tracks.y])
        heading = tracks.heading
        speed = tracks.speed
    else:
        est = run_filter(tracks, filter_params, road if source == "causal" else None,
                         smooth=source == "smooth")  # fmt: skip
        xy, heading, speed = est.x[:, :2], est.x[:, 2], est.x[:, 3]
    prm = policy_params or RESIDUALS[source]
    n = len(tracks)
    policy = np.empty(n, dtype=object)
    change = np.zeros(n, dtype=np.int64)
    online_policy = np.empty(n, dtype=object)
    online_prob = np.zeros(n)
    for tid, idx in tracks.groups():
        if len(idx) < 2:
            raise SegmentationError(f"track {tid!r} has {len(idx)} row, too short to segment")
        if speed is None:
            step = np.hypot(*np.diff(xy[idx], axis=0).T) / dt
            v = np.concatenate([[step[0]], step])
        else:
            v = speed[idx]
        segs, on_pol, on_prob = segment_track(xy[idx], heading[idx], v, dt, road, champ, prm)
        for seg in merge_runs(segs):
            rows = idx[seg.start : seg.end + 1]
            policy[rows] = seg.policy
            change[idx[seg.start]] = 1
        online_policy[idx] = on_pol
        online_prob[idx] = on_prob
    extra: dict[str, NDArray[np.generic]] = dict(tracks.extra)
    if tracks.policy is not None:
        extra["true_policy"] = tracks.policy
    extra["changepoint"] = change
    if online:
        extra["online_policy"] = online_policy.astype(str)
        extra["online_probability"] = online_prob
    return tracks.replace(policy=policy.astype(str), extra=extra)
