"""Observation encoding: a Scene and the ego to the observation array (or dict)."""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from roundabout_env.envs.decision import EGO_DECISION_FEATURES, NEIGHBOUR_DECISION_FEATURES
from roundabout_env.scene import Scene

FloatArray = NDArray[np.float64]
EGO_FEATURES = 5
NEIGHBOUR_FEATURES = 15
#: Every observation component is clipped to +-OBS_BOUND (m, m/s): far beyond any
#: distance in the sensor range or along a route, but finite for the space checks.
OBS_BOUND = 1000.0


class ObservationEncoder:
    """Owns the observation space; the layout is in :class:`RoundaboutEnv`'s docstring.

    Args:
        neighbours: K, the number of nearest cars with a row.
        horizon: Forecast horizon, s: rows carry the most likely hypothesis at
            horizon/3, 2 horizon/3 and horizon.
        obs_format: ``box`` (one flat float32 vector) or ``dict`` (``ego``, ``neighbours``).
        intent: Rows carry the neighbour intent (one more column).
        decision: The ego and every row carry the gap-acceptance features
            (:mod:`roundabout_env.envs.decision`): two more of each.
    """

    def __init__(
        self,
        neighbours: int,
        horizon: float,
        obs_format: Literal["box", "dict"],
        intent: bool = False,
        decision: bool = False,
    ) -> None:
        self.k = neighbours
        self.horizon = horizon
        self.obs_format = obs_format
        self.intent = intent
        self.decision = decision
        #: ego features: 5, or 7 with the decision features
        self.ego = EGO_FEATURES + EGO_DECISION_FEATURES * int(decision)
        #: features per neighbour row: 15, one more with the intent, two with the decision
        self.row = NEIGHBOUR_FEATURES + int(intent) + NEIGHBOUR_DECISION_FEATURES * int(decision)
        self.space: spaces.Space[Any]
        if obs_format == "box":
            n = self.ego + self.row * neighbours
            self.space = spaces.Box(-OBS_BOUND, OBS_BOUND, (n,), np.float32)
        else:
            self.space = spaces.Dict({
                "ego": spaces.Box(-OBS_BOUND, OBS_BOUND, (self.ego,), np.float32),
                "neighbours": spaces.Box(
                    -OBS_BOUND, OBS_BOUND, (neighbours, self.row), np.float32
                ),
            })  # fmt: skip

    def encode(
        self,
        ego_features: FloatArray,
        ego_xy: FloatArray,
        ego_heading: float,
        scene: Scene,
        decision: tuple[FloatArray, FloatArray] | None = None,
    ) -> Any:
        """The observation of ``ego_features`` (5,) and the K nearest cars of ``scene``.

        The rows are in the frame of an ego at ``ego_xy`` (m) heading ``ego_heading`` (rad).
        ``decision``: the ego's (2,) and the cars' (N, 2) gap-acceptance features
        (:func:`~roundabout_env.envs.decision.decision_features`), needed with ``decision``.
        """
        feats = self.neighbour_rows(scene, float(ego_xy[0]), float(ego_xy[1]), ego_heading)
        if self.decision:
            if decision is None:
                raise ValueError("this encoder needs the decision features")
            ego_features = np.concatenate([ego_features, decision[0]])
            if len(feats):
                feats = np.column_stack([feats, decision[1]])
        table = np.zeros((self.k, self.row))
        if len(feats):
            order = np.argsort(np.hypot(feats[:, 1], feats[:, 2]))[: self.k]
            table[: len(order)] = feats[order]
        ego = np.clip(ego_features, -OBS_BOUND, OBS_BOUND)
        table = np.clip(table, -OBS_BOUND, OBS_BOUND)
        if self.obs_format == "box":
            return np.concatenate([ego, table.ravel()]).astype(np.float32)
        return {"ego": ego.astype(np.float32), "neighbours": table.astype(np.float32)}

    def neighbour_rows(self, scene: Scene, ex: float, ey: float, eh: float) -> FloatArray:
        """(N, 15) rows (16 with ``intent``) of the cars of ``scene``, scene order, ego frame."""
        n = len(scene.ids)
        if not n:
            return np.zeros((0, NEIGHBOUR_FEATURES + int(self.intent)))
        c, sn = math.cos(eh), math.sin(eh)

        def frame(px: FloatArray, py: FloatArray) -> tuple[FloatArray, FloatArray]:
            dx, dy = px - ex, py - ey
            return c * dx + sn * dy, -sn * dx + c * dy

        times = scene.times
        steps = [int(np.argmin(np.abs(times - self.horizon * k / 3.0))) for k in (1, 2, 3)]
        fut = np.array([hyps[0][2][steps] for hyps in scene.hypotheses])  # (N, 3, 2)
        rx, ry = frame(scene.xy[:, 0], scene.xy[:, 1])
        fx, fy = frame(fut[..., 0], fut[..., 1])
        rel = scene.heading - eh
        sx, sy = scene.std[:, 0], scene.std[:, 1]
        cols = [np.ones(n), rx, ry, np.cos(rel), np.sin(rel), scene.speed, sx, sy]
        cols += [scene.merge_probability]
        cols += [fx[:, 0], fy[:, 0], fx[:, 1], fy[:, 1], fx[:, 2], fy[:, 2]]
        if self.intent:
            cols.append(scene.leave_probability)
        return np.column_stack(cols)
