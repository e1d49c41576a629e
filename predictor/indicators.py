"""Turn indicators as a measured exit cue: codes, a sensing model and its likelihood.

Codes (the optional ``indicator`` column of a trajectory table, and every array here):
``0`` none, ``1`` right, ``2`` left (:data:`INDICATOR_NAMES`). SUMO sets the right
blinker on a ring car whose next edge is an exit, all along the ring edge before it (every
ring -> exit sample of the paper recording had it, no ring -> ring sample did).

Two things stand between a car's intent and what the ego sees:

- **Driver compliance**: a share ``compliance`` of drivers signal their exit; the others
  (drawn once per driver) never signal.
- **Detection**: per sensor frame, a lit indicator is missed with probability
  ``miss_rate``, and an unlit one is reported lit with probability ``false_rate``.

:func:`exit_likelihood_ratio` turns a car's recent detections (``on`` of the last
``frames`` frames showed the right indicator) into the likelihood ratio of "leaves at the
next exit" against "stays on", which the forecaster multiplies into its exit prior:

    LR = [c (1-m)^k m^(n-k) + (1-c) f^k (1-f)^(n-k)] / [f^k (1-f)^(n-k)]

with c compliance, m miss rate, f false rate, k = on, n = frames. A car that shows
nothing lowers the exit probability (LR -> 1 - c + c (m / (1-f))^n), a car that shows
it most frames raises it steeply; with compliance 0 the ratio is 1 (no evidence).
Frames are taken as independent (a detector's errors are correlated in time, so the
ratio is capped at ``max_ratio``).

Defaults (:class:`IndicatorModel`): compliance 0.5 (field studies of roundabout exits
count 30-75% of drivers signalling; 0.5 is the pessimistic middle), miss rate 0.2 per
frame and false rate 0.02 per frame (a camera classifier that sees a blinking lamp in
most frames of a 10 Hz stream, and rarely calls a brake light or reflection a blinker),
a window of 1 s (SUMO signals the whole ring edge before the exit, real drivers from
about the exit before theirs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

NONE, RIGHT, LEFT = 0, 1, 2
INDICATOR_NAMES = ("none", "right", "left")

IntArray = NDArray[np.int8]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class IndicatorModel:
    """How indicators reach the ego: driver compliance and per-frame detection errors.

    Attributes:
        compliance: Share of drivers who signal their exit (drawn once per driver).
        miss_rate: P(a lit indicator is not detected) per frame.
        false_rate: P(an unlit indicator is detected as lit) per frame.
        window: Seconds of detections the exit cue counts.
        max_ratio: Cap of the likelihood ratio (either way), since frames are not
            independent.
    """

    compliance: float = 0.5
    miss_rate: float = 0.2
    false_rate: float = 0.02
    window: float = 1.0
    max_ratio: float = 100.0

    def __post_init__(self) -> None:
        for name in ("compliance", "miss_rate", "false_rate"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"IndicatorModel.{name} must be in [0, 1], got {v!r}")
        for name in ("window", "max_ratio"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"IndicatorModel.{name} must be a positive number, got {v!r}")
        if self.max_ratio < 1.0:
            raise ValueError(f"IndicatorModel.max_ratio must be at least 1, got {self.max_ratio!r}")


def indicator_codes(names: NDArray[np.str_] | list[str]) -> IntArray:
    """Codes of indicator names (``none``, ``right``, ``left``); ValueError on others."""
    arr = np.asarray(names, dtype=np.str_)
    out = np.zeros(arr.shape, dtype=np.int8)
    ok = np.zeros(arr.shape, dtype=bool)
    for code, name in enumerate(INDICATOR_NAMES):
        hit = arr == name
        out[hit], ok[hit] = code, True
    if not ok.all():
        bad = str(arr[~ok].reshape(-1)[0])
        raise ValueError(f"indicator must be one of {', '.join(INDICATOR_NAMES)}, got {bad!r}")
    return out


def sense(
    true: IntArray,
    complies: BoolArray,
    model: IndicatorModel,
    rng: np.random.Generator,
) -> IntArray:
    """What a sensor reports of indicators ``true`` (codes) of drivers ``complies``.

    A non-complying driver's indicator is dark; a lit one is missed with ``miss_rate``;
    a dark one is reported as right or left (equally) with ``false_rate``.
    """
    true = np.asarray(true, dtype=np.int8)
    lit = (true != NONE) & np.asarray(complies, dtype=bool)
    u = rng.random(true.shape)
    side = rng.random(true.shape) < 0.5
    out = np.where(lit & (u >= model.miss_rate), true, NONE).astype(np.int8)
    false = ~lit & (u < model.false_rate)
    out[false] = np.where(side[false], RIGHT, LEFT)
    return out


def exit_likelihood_ratio(
    on: NDArray[np.int64] | NDArray[np.intp],
    frames: NDArray[np.int64] | NDArray[np.intp],
    model: IndicatorModel,
) -> NDArray[np.float64]:
    """Likelihood ratio of "leaves at the next exit" over "stays", per car (see module doc).

    ``on``: right-indicator detections among the last ``frames`` frames. 1 where
    ``frames`` is 0 (nothing seen: no evidence).
    """
    k = np.asarray(on, dtype=np.float64)
    n = np.asarray(frames, dtype=np.float64)
    if np.any(k < 0) or np.any(k > n):
        raise ValueError("exit_likelihood_ratio: detections must lie in [0, frames]")
    c, m, f = model.compliance, model.miss_rate, model.false_rate
    eps = 1e-12
    # log of the two binomial likelihoods (the binomial coefficient cancels)
    log_sig = k * math.log(max(1.0 - m, eps)) + (n - k) * math.log(max(m, eps))
    log_dark = k * math.log(max(f, eps)) + (n - k) * math.log(max(1.0 - f, eps))
    diff = np.clip(log_sig - log_dark, -700.0, 700.0)
    ratio = c * np.exp(diff) + (1.0 - c)
    ratio = np.clip(ratio, 1.0 / model.max_ratio, model.max_ratio)
    return np.where(n > 0, ratio, 1.0)
