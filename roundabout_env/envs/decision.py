"""Gap-acceptance features: when each car reaches the ego's entry point, and the ego its own.

The decision an ego faces at a roundabout is whether the next ring car passes its entry
point before it could be through. These features put that decision in the observation, from
the scene of the observation mode (``predicted``: the forecaster's route hypotheses; ``truth``
and ``measured``: one constant-velocity hypothesis per car), so a learning agent does not
have to learn the geometry of hypotheses in the ego frame first.

The ego's times are those of a **go plan**: from its speed now, accelerate at ``GO_ACCEL``
up to ``GO_SPEED`` and hold it (the plan the scripted gap-acceptance agent checks, see
:class:`agents.scripted.GapParams`). A car **reaches** the entry point when a hypothesis'
mean position first comes within ``CONFLICT_RADIUS`` of it (a lane's width: a car that
close is in the entry's conflict area). A hypothesis that has not reached it within the
horizon but is still closing in on it at the horizon (by more than ``CLOSING_SPEED``)
reaches it at the horizon plus its remaining straight-line distance over that closing
speed; one that does not close in never does (``NEVER``). Times are capped at ``NEVER``.

The ego's **braking margin** is its distance to the yield line less the distance it needs
to stop at ``COMFORT_DECEL`` (``d - v^2 / (2 b)``, m): the last moment to decide to wait is
when it reaches 0. In trials of imitation (:mod:`agents.imitation`), students without it
kept the cruise speed past the point where the teacher began to brake for a closed gap.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from roundabout_env.scene import Scene

FloatArray = NDArray[np.float64]

#: Acceleration of the ego's go plan, m/s^2.
GO_ACCEL = 2.0
#: Speed the go plan accelerates to, m/s.
GO_SPEED = 9.0
#: A car this close to the ego's entry point is in its conflict area, m.
CONFLICT_RADIUS = 3.5
#: A hypothesis closing in on the entry point slower than this at the horizon never reaches it.
CLOSING_SPEED = 0.5
#: The time given for "does not reach it" (and the cap of every time), s.
NEVER = 10.0
#: The deceleration the ego's braking margin is reckoned with, m/s^2 (a comfortable one).
COMFORT_DECEL = 2.5
#: Ego features added: time to the yield line, time to the entry point (go plan), s; and
#: the braking margin, m.
EGO_DECISION_FEATURES = 3
#: Neighbour features added: its time to the entry point, P(it passes it before the ego).
NEIGHBOUR_DECISION_FEATURES = 2


def go_time(distance: float, speed: float) -> float:
    """Seconds the go plan takes to drive ``distance`` m from ``speed`` m/s (0 if <= 0)."""
    if distance <= 0.0:
        return 0.0
    v0 = min(max(speed, 0.0), GO_SPEED)
    t_acc = (GO_SPEED - v0) / GO_ACCEL
    d_acc = v0 * t_acc + 0.5 * GO_ACCEL * t_acc**2
    if distance <= d_acc:
        t = (-v0 + math.sqrt(v0 * v0 + 2.0 * GO_ACCEL * distance)) / GO_ACCEL
    else:
        t = t_acc + (distance - d_acc) / max(speed, GO_SPEED)
    return min(t, NEVER)


def reach_time(mean: FloatArray, times: FloatArray, point: FloatArray) -> float:
    """When the positions ``mean`` (H, 2) at ``times`` (H,) first come near ``point``, s.

    0 if the first is already within ``CONFLICT_RADIUS``; see the module docstring for
    hypotheses that get there only after the horizon.
    """
    dist = np.hypot(mean[:, 0] - point[0], mean[:, 1] - point[1])
    near = np.flatnonzero(dist < CONFLICT_RADIUS)
    if len(near):
        return float(times[near[0]]) if near[0] > 0 else 0.0
    if len(times) < 2:
        return NEVER
    closing = float(dist[-2] - dist[-1]) / float(times[-1] - times[-2])
    if closing <= CLOSING_SPEED:
        return NEVER
    return min(float(times[-1]) + (float(dist[-1]) - CONFLICT_RADIUS) / closing, NEVER)


def decision_features(
    scene: Scene, entry_point: FloatArray, to_yield: float, to_entry: float, speed: float
) -> tuple[FloatArray, FloatArray]:
    """(ego features (3,), neighbour rows (N, 2)) of the cars of ``scene``, scene order.

    Args:
        scene: The cars, their forecast hypotheses most likely first.
        entry_point: (2,) where the ego's entry joins the ring, world m.
        to_yield: Route distance from the ego's front bumper to its yield line, m.
        to_entry: Route distance from its front bumper to the entry point, m.
        speed: The ego's speed, m/s.

    Returns:
        Ego: the go plan's time to the yield line and to the entry point (0 once past),
        and the braking margin (m; negative once it could not stop comfortably).
        Rows: each car's time to reach the entry point under its most likely hypothesis,
        and the probability (summed over its hypotheses) that it reaches it before the ego
        under the go plan. Once the ego is past its entry point, every car's time is
        ``NEVER`` and its probability 0: the gap is taken.
    """
    t_entry = go_time(to_entry, speed)
    margin = to_yield - max(speed, 0.0) ** 2 / (2.0 * COMFORT_DECEL)
    ego = np.array([go_time(to_yield, speed), t_entry, margin])
    n = len(scene.ids)
    rows = np.zeros((n, NEIGHBOUR_DECISION_FEATURES))
    rows[:, 0] = NEVER
    if n == 0 or to_entry <= 0.0:
        return ego, rows
    times = scene.times
    for j, hyps in enumerate(scene.hypotheses):
        first = 0.0
        for k, (_, p, mean) in enumerate(hyps):
            t = reach_time(mean, times, entry_point)
            if k == 0:
                rows[j, 0] = t
            if t < t_entry:
                first += p
        rows[j, 1] = min(first, 1.0)
    return ego, rows
