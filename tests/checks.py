"""Checks shared by the env tests."""

from __future__ import annotations

import warnings
from typing import Any


def assert_checkers_pass(env: Any) -> None:
    """gymnasium's and stable-baselines3's env checkers pass on ``env``, without a warning."""
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
