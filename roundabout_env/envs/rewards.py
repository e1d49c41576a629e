"""Reward terms and the end of an episode."""

from __future__ import annotations

from roundabout_env.config import RewardWeights

#: How far into its exit (m along the route past the exit's start) the ego has succeeded.
SUCCESS_DISTANCE = 20.0


def reached_exit(arrived: bool, collided: bool, progress: float, to_exit: float) -> bool:
    """Whether the ego succeeded, without a collision.

    That is: SUMO took it off at its route's end, or it drove ``SUCCESS_DISTANCE`` into its
    exit (``progress`` and ``to_exit`` are m along the route from its start).
    """
    return arrived or (not collided and progress >= to_exit + SUCCESS_DISTANCE)


def terminated(success: bool, collided: bool) -> bool:
    """An episode ends on a collision or a success."""
    return bool(collided or success)


def reward_terms(
    w: RewardWeights,
    *,
    driven: float,
    success: bool,
    collided: bool,
    period: float,
    accel: float,
) -> dict[str, float]:
    """The named reward terms of one decision step (their sum is the reward).

    Args:
        w: The weights.
        driven: Metres the ego drove in the step.
        success: Whether the ego reached its exit in the step.
        collided: Whether it collided in the step.
        period: Seconds of the step (the decision period).
        accel: The commanded acceleration, m/s^2 (harsh braking below ``-w.harsh_decel``).
    """
    # a term that is off is 0.0, not a negative weight times 0 (-0.0)
    return {
        "progress": w.progress * driven,
        "success": w.success if success else 0.0,
        "collision": w.collision if collided else 0.0,
        "time": w.time * period,
        "harsh_braking": w.harsh_braking * period if -accel > w.harsh_decel else 0.0,
    }
