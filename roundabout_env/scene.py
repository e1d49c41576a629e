"""What an ego knows at one decision step, as returned in the environment's ``info``.

Frozen dataclasses rather than dicts of arrays: their arrays change size with the number
of cars in range, and Gymnasium's vector environments stack dict entries into one array
per key, which only works for fixed shapes; an object is passed through per environment.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: One forecast hypothesis of a car: (name, probability, mean positions (H, 2) m).
Hypothesis = tuple[str, float, FloatArray]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b))
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


class _ArrayEq:
    """Equality field by field, arrays compared whole (dataclass ``==`` would be ambiguous)."""

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))  # type: ignore[arg-type]

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, eq=False)
class Scene(_ArrayEq):
    """The cars the ego observes, world frame (what the observation rows are built from).

    Attributes:
        ids: SUMO ids of the cars (N).
        xy: (N, 2) positions, m.
        heading: (N,) headings, rad CCW from +x.
        speed: (N,) speeds, m/s.
        std: (N, 2) standard deviations of x and y, m.
        merge_probability: (N,) probability that each is merging now.
        times: (H,) forecast times after now, s.
        hypotheses: Per car, its forecast hypotheses, most likely first (probabilities sum
            to 1): the forecaster's routes in ``predicted`` mode, else one constant-velocity
            hypothesis.
        indicator: (N,) int8 turn indicator each car shows the ego, codes 0 none, 1 right,
            2 left (:mod:`predictor.indicators`): SUMO's in ``truth`` mode, as sensed
            (driver compliance, missed and false detections) in ``measured`` and
            ``predicted``. Left out, all none.
        leave_probability: (N,) probability that each car leaves the ring (or is past the
            ego's entry, or more than 60 m of route from it) before the ego's entry, from
            its route hypotheses (:meth:`predictor.forecast.Forecaster.reach_probability`);
            1 once the ego is past its entry; 0.5 (unknown) where not computed (the
            environment computes it with ``neighbour_intent``).
    """

    ids: tuple[str, ...]
    xy: FloatArray
    heading: FloatArray
    speed: FloatArray
    std: FloatArray
    merge_probability: FloatArray
    times: FloatArray
    hypotheses: tuple[tuple[Hypothesis, ...], ...]
    indicator: NDArray[np.int8] = field(default_factory=lambda: np.zeros(0, dtype=np.int8))
    leave_probability: FloatArray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        n = len(self.ids)
        leave = np.asarray(self.leave_probability, dtype=np.float64)
        if leave.shape == (0,) and n:
            leave = np.full(n, 0.5)
        if leave.shape != (n,):
            raise ValueError(f"leave_probability has shape {leave.shape}, expected ({n},)")
        object.__setattr__(self, "leave_probability", leave)
        ind = np.asarray(self.indicator, dtype=np.int8)
        if ind.shape == (0,) and n:
            ind = np.zeros(n, dtype=np.int8)
        if ind.shape != (n,):
            raise ValueError(f"indicator has shape {ind.shape}, expected ({n},)")
        object.__setattr__(self, "indicator", ind)


@dataclass(frozen=True, eq=False)
class EgoState(_ArrayEq):
    """The ego car and its route.

    Attributes:
        xy: (2,) position, m.
        heading: rad CCW from +x.
        speed: m/s.
        lane: SUMO lane id it is on.
        acceleration: Acceleration commanded in the last step, m/s^2.
        entry_point: (2,) where its entry joins the ring, m.
        route_xy: (M, 2) centreline of its route from the start of its approach lane, m.
        route_position: Its arc length along ``route_xy``, m.
        ring_position: Arc length of the yield line (end of the approach) along it, m.
    """

    xy: FloatArray
    heading: float
    speed: float
    lane: str
    acceleration: float
    entry_point: FloatArray
    route_xy: FloatArray
    route_position: float
    ring_position: float
