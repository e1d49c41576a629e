"""Action decoding: the agent's action to the ego's commanded acceleration (m/s^2)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from roundabout_env.config import ActionType


class ActionDecoder:
    """Owns the action space and turns an action into an acceleration, m/s^2.

    ``discrete``: ``Discrete(4)``: 0 brake hard (``-max_decel``), 1 brake
    (``-max_decel / 2``), 2 keep speed, 3 accelerate (``max_accel``). ``continuous``:
    ``Box(-1, 1, (1,), float32)``, the normalised acceleration: ``a * max_accel`` for
    ``a >= 0``, ``a * max_decel`` for ``a < 0``.
    """

    def __init__(self, action_type: ActionType, max_accel: float, max_decel: float) -> None:
        self.action_type = action_type
        self.max_accel = max_accel
        self.max_decel = max_decel
        self.space: spaces.Space[Any]
        if action_type == "discrete":
            self.space = spaces.Discrete(4)
        else:
            self.space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def acceleration(self, action: Any) -> float:
        """The commanded acceleration of ``action``, m/s^2.

        Raises:
            ValueError: An action outside the space (named in the message).
        """
        if self.action_type == "discrete":
            if isinstance(action, np.ndarray) and action.shape == ():
                action = action.item()
            if (
                isinstance(action, bool)
                or not isinstance(action, (int, np.integer))
                or not 0 <= int(action) < 4
            ):
                raise ValueError(
                    "action must be an int in 0..3 (brake hard, brake, keep, accelerate), "
                    f"got {action!r}"
                )
            return (-self.max_decel, -self.max_decel / 2.0, 0.0, self.max_accel)[int(action)]
        arr = np.asarray(action, dtype=np.float64).reshape(-1)
        if arr.shape != (1,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"action must be one finite acceleration (shape (1,)), got {action!r}")
        if not (-1.0 - 1e-6 <= arr[0] <= 1.0 + 1e-6):
            raise ValueError(f"action {arr[0]:g} is outside [-1, 1] (the normalised acceleration)")
        a = float(np.clip(arr[0], -1.0, 1.0))
        return a * self.max_accel if a >= 0 else a * self.max_decel
