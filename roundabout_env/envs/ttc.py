"""Ground-truth time to collision of oriented car boxes (``info["ttc"]``)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

#: The box each car is (a passenger car's size; SUMO's types are 4.3-5 m, buses longer), m;
#: and the longest TTC reported, s.
CAR_LENGTH = 5.0
CAR_WIDTH = 1.8
TTC_HORIZON = 5.0


def time_to_collision(
    ego_xy: ArrayLike,
    ego_heading: float,
    ego_speed: float,
    others_xy: ArrayLike,
    others_heading: ArrayLike,
    others_speed: ArrayLike,
    *,
    length: float = CAR_LENGTH,
    width: float = CAR_WIDTH,
    horizon: float = TTC_HORIZON,
) -> float:
    """Time (s) until the ego's box and another car's box first overlap.

    Both cars hold their current velocity (speed m/s along heading rad); each is a
    ``length`` x ``width`` m rectangle, and the other car's rectangle is taken into the
    ego's frame as the box that bounds it there (so a car passing in the opposite lane, 3 m
    to the side, never counts, and one crossing at right angles does). 0 while they
    overlap; ``inf`` when no overlap comes within ``horizon`` s, or there are no others.

    Args:
        ego_xy: (2,) ego centre, m.
        ego_heading: rad CCW from +x.
        ego_speed: m/s.
        others_xy: (N, 2) centres of the other cars, m.
        others_heading: (N,) rad.
        others_speed: (N,) m/s.
        length: Box length, m.
        width: Box width, m.
        horizon: The longest time looked ahead, s.
    """
    oxy = np.asarray(others_xy, dtype=np.float64).reshape(-1, 2)
    if not len(oxy):
        return math.inf
    oh = np.asarray(others_heading, dtype=np.float64).reshape(-1)
    ov = np.asarray(others_speed, dtype=np.float64).reshape(-1)
    exy = np.asarray(ego_xy, dtype=np.float64).reshape(2)
    c, sn = math.cos(ego_heading), math.sin(ego_heading)
    d = oxy - exy
    ego_v = ego_speed * np.array([np.cos(ego_heading), np.sin(ego_heading)])
    w = ov[:, None] * np.column_stack([np.cos(oh), np.sin(oh)]) - ego_v
    px, py = c * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + c * d[:, 1]
    vx, vy = c * w[:, 0] + sn * w[:, 1], -sn * w[:, 0] + c * w[:, 1]
    rel = oh - ego_heading
    half_l, half_w = length / 2.0, width / 2.0
    hx = half_l + half_l * np.abs(np.cos(rel)) + half_w * np.abs(np.sin(rel))
    hy = half_w + half_l * np.abs(np.sin(rel)) + half_w * np.abs(np.cos(rel))
    enter = np.zeros(len(oxy))
    leave = np.full(len(oxy), np.inf)
    for p, v, h in ((px, vx, hx), (py, vy, hy)):  # slab method, one axis at a time
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-h - p) / v, (h - p) / v
        still = np.abs(v) < 1e-9
        lo = np.where(still, np.where(np.abs(p) < h, -np.inf, np.inf), np.minimum(t1, t2))
        hi = np.where(still, np.where(np.abs(p) < h, np.inf, -np.inf), np.maximum(t1, t2))
        enter, leave = np.maximum(enter, lo), np.minimum(leave, hi)
    hit = (enter <= leave) & (leave >= 0.0) & (enter <= horizon)
    return float(enter[hit].min()) if hit.any() else math.inf
