"""Each driver's speed factor: how fast it drives relative to the speed limit.

Drivers differ in how fast they go where nothing holds them back: SUMO draws each
vehicle's ``speedFactor`` (normal, mean 1, deviation 0.1 by default) and drives it at the
lane's limit times that factor; recorded drivers keep a personal margin over or under the
limit too. Over 3 s this matters: a car leaving the paper roundabout at 12 m/s that wants
13.89 x 1.1 m/s is 2 m further than one that wants 13.89. With the mean factor for every
car, the forecast's error at 3 s on the exit lanes was 2.03 m; with each car's true factor
it was 0.89 m (paper scenario, 300 s, paper noise).

:class:`SpeedFactorModel` estimates the factor ``f`` of every car from its estimated
speeds, a posterior on a grid of factors updated with every measured frame on a lane
with a known limit ``L`` (approach, ring and exit lanes; not the junction lanes, where the
matched lane and the lane whose limit binds differ). A car either drives free, at
``f L`` (its estimated speed ``v`` then is ``N(f L, s^2)``, ``s`` the estimate's speed
std), or is held back (behind a leader, braking for a slower lane, yielding), at any
speed up to ``f L`` (uniform on ``[0, f L]``, blurred by the same ``s``): the likelihood
of one frame is ``free_share N(v; f L, s) + (1 - free_share) P(v | held back)``. A pure
bound (``f >= v / L``, held back always) let the estimate's speed noise (0.72 m/s rms on
paper) drag the factor up: 0.12-0.14 too high on average, 4.0-4.2 m FDE; the mixture
gives the true factor within 0.019 rms (bias -0.005) on paper, 0.017-0.040 on the other
roundabouts. Consecutive frames' speed errors are correlated (the filter smooths), so a
frame counts ``dt / correlation_time`` of an independent sample. Measured (FDE at 3 s
of the interaction-aware forecast, 300 s, paper noise, no indicators, the mean factor
-> the estimated one): paper 3.04 -> 2.44 m, three-arm 2.71 -> 2.10, two-lane 3.21 ->
2.68, mini 3.41 -> 3.17; ``free_share`` 0.3 / 0.6 and correlation times 0.33-1 s all
within 0.04 m of each other. Frames under ``min_ratio`` of the limit are left out: a car
queued at half the limit for 10 s had its factor pulled to 0.55 without that.

Cost: one compiled call per frame for all cars. Updating every car on every frame on a
grid of 0.01 cost 6.3 us per car per frame (2-core VM), a third of the stack's budget;
each car every ``update_period`` = 0.5 s (staggered) on a grid of 0.02 costs 0.58 us, for
0.01 m more FDE at 3 s (paper 2.46 -> 2.48 m, three-arm 2.14 -> 2.15, mini 3.21 -> 3.21).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from predictor._jit import njit
from predictor.validation import require_positive

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class SpeedFactorModel:
    """Prior and likelihood of the drivers' speed factors (see the module doc).

    Attributes:
        prior_mean: Mean factor of the drivers (SUMO's ``speedFactor`` mean 1).
        prior_std: Their spread (SUMO's default ``speedDev`` 0.1).
        free_share: Prior share of frames in which a car drives free, at its factor times
            the limit.
        correlation_time: How long a filtered speed's error lasts, s: a frame counts
            ``dt / correlation_time`` of an independent sample.
        low: Smallest factor of the grid.
        high: Largest factor of the grid.
        step: Grid spacing.
        min_speed_std: Floor of the speed std used in the likelihood, m/s (clean states
            carry a tiny covariance).
        min_ratio: Frames slower than this times the limit are no evidence (a queue, a
            car yielding): 3 prior stds under the prior mean.
        update_period: Each car's evidence is taken every this many seconds (its frames
            in between are left out, the cars staggered), each update counting
            ``update_period / correlation_time`` of an independent sample.
    """

    prior_mean: float = 1.0
    prior_std: float = 0.1
    free_share: float = 0.5
    correlation_time: float = 1.0
    low: float = 0.5
    high: float = 1.6
    step: float = 0.02
    min_speed_std: float = 0.1
    min_ratio: float = 0.7
    update_period: float = 0.5

    def __post_init__(self) -> None:
        require_positive(self, "prior_mean", "prior_std", "free_share", "correlation_time",
                         "low", "high", "step", "min_speed_std", "min_ratio",
                         "update_period")  # fmt: skip
        if self.free_share >= 1.0:
            raise ValueError(
                f"SpeedFactorModel.free_share must be below 1, got {self.free_share!r}"
            )
        if not self.low < self.prior_mean < self.high:
            raise ValueError("SpeedFactorModel: prior_mean must lie between low and high, got "
                             f"{self.low!r} < {self.prior_mean!r} < {self.high!r}")  # fmt: skip

    def grid(self) -> FloatArray:
        """The factors the posterior is kept at, (G,)."""
        count = round((self.high - self.low) / self.step) + 1
        return np.linspace(self.low, self.high, count)

    def log_prior(self) -> FloatArray:
        """Log prior density on :meth:`grid` (up to a constant), (G,)."""
        z = (self.grid() - self.prior_mean) / self.prior_std
        out: FloatArray = -0.5 * z * z
        return out

    def grid_prior_mean(self) -> float:
        """The prior's mean on :meth:`grid`: a car's factor before any evidence."""
        w = np.exp(self.log_prior())
        return float((w * self.grid()).sum() / w.sum())


@njit
def update_factors(
    loglik: FloatArray,
    means: FloatArray,
    slots: IntArray,
    speed: FloatArray,
    speed_std: FloatArray,
    limit: FloatArray,
    grid: FloatArray,
    weight: float,
    free_share: float,
    min_std: float,
    min_ratio: float,
    frame: int,
    every: int,
) -> None:
    """Add one frame's evidence to the log posteriors ``loglik[slots[i]]`` (in place).

    Car ``i`` drove at ``speed[i]`` (std ``speed_std[i]``) where the limit is
    ``limit[i]``; a limit that is not a positive number (NaN: unknown, or a lane that
    does not count) or a speed under ``min_ratio`` of it leaves its row as it is, and so
    does a frame that is not the car's turn (slot ``s`` updates when ``(frame + s) %
    every == 0``). An updated row is shifted to a maximum of 0 and its posterior mean
    stored in ``means[slots[i]]``.
    """
    root2 = math.sqrt(2.0)
    norm = 1.0 / math.sqrt(2.0 * math.pi)
    for i in range(slots.shape[0]):
        lim = limit[i]
        v = speed[i]
        slot = slots[i]
        if not (lim > 0.0 and v >= min_ratio * lim) or (frame + slot) % every != 0:
            continue
        sv = max(speed_std[i], min_std)
        row = loglik[slot]
        # P(v | held back) needs Phi(-v / s) only while it is not negligible
        low = 0.5 * math.erfc(v / (sv * root2)) if v < 8.0 * sv else 0.0
        top = -math.inf
        for g in range(grid.shape[0]):
            fl = grid[g] * lim
            z = (v - fl) / sv
            free = norm * math.exp(-0.5 * z * z) / sv
            # P(v | held back): speed uniform on [0, f L], plus the estimate's noise
            held = (0.5 * math.erfc(-(fl - v) / (sv * root2)) - low) / fl
            row[g] += weight * math.log(free_share * free + (1.0 - free_share) * held + 1e-300)
            top = max(top, row[g])
        num = 0.0
        den = 0.0
        for g in range(grid.shape[0]):
            row[g] -= top
            w = math.exp(row[g])
            num += w * grid[g]
            den += w
        means[slot] = num / den
