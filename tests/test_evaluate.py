"""Evaluation statistics and per-episode counts, against values worked out by hand."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from agents import evaluate as ev
from roundabout_env.config import RoundaboutConfig


class _ScriptedEnv:
    """A stand-in env: each episode replays a list of ego accelerations, then terminates."""

    def __init__(self, episodes: dict[int, list[float]]) -> None:
        self.episodes = episodes
        self.config = RoundaboutConfig()
        self.unwrapped = self
        self._accels: list[float] = []
        self._k = 0

    def reset(self, seed: int) -> tuple[Any, dict[str, Any]]:
        self._accels, self._k = self.episodes[seed], 0
        return None, {"time": 60.0}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        a = self._accels[self._k]
        self._k += 1
        done = self._k == len(self._accels)
        info = {"ttc": 9.0, "ego": SimpleNamespace(acceleration=a), "collision": False,
                "is_success": done, "time": 60.0 + 0.5 * self._k, "route": (0, 2)}  # fmt: skip
        return None, 0.0, done, False, info

    def close(self) -> None:
        pass


class _Agent:
    def reset(self) -> None:
        pass

    def act(self, obs: Any, info: dict[str, Any]) -> int:
        return 0


def test_harsh_braking_events_count_onsets_not_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    # documented default: braking harder than 4 m/s^2 is harsh
    assert RoundaboutConfig().reward.harsh_decel == 4.0
    episodes = {
        1: [-6.0, -6.0, -6.0, 0.0, -6.0],  # two onsets (steps 1 and 5), four harsh steps
        2: [-6.0, -4.0, -3.0, 0.0],  # -4 is not beyond 4 m/s^2: one onset
    }
    env = _ScriptedEnv(episodes)
    monkeypatch.setattr(ev, "make_eval_env", lambda spec, **kw: env)
    monkeypatch.setattr(ev, "_make_agent", lambda spec, e: _Agent())
    results = ev.run_episodes(ev.AgentSpec("stub", "truth"), [1, 2])
    assert [r.harsh_events for r in results] == [2, 1]
    assert [r.outcome for r in results] == ["success", "success"]
    assert [r.time for r in results] == [pytest.approx(2.5), pytest.approx(2.0)]  # 5, 4 x 0.5 s


def test_bootstrap_gives_the_95_percent_interval_of_the_mean() -> None:
    values = np.arange(100.0)
    lo, hi = ev.bootstrap(values, np.mean)
    # mean 49.5; population sd sqrt((100^2 - 1) / 12) = 28.87, standard error 28.87 / 10;
    # a 95% interval is about 2 x 1.96 x 2.887 = 11.3 wide (a 50% one would be 3.9)
    assert lo < 49.5 < hi
    assert hi - lo == pytest.approx(2 * 1.96 * 28.87 / 10, rel=0.15)
    assert 49.5 - lo == pytest.approx(5.66, rel=0.2) and hi - 49.5 == pytest.approx(5.66, rel=0.2)


def test_wilson_interval_of_99_successes_in_200() -> None:
    # p = 0.495, z = 1.96, z^2 = 3.8416, n = 200:
    # den = 1 + 3.8416/200 = 1.019208; mid = (0.495 + 3.8416/400) / den = 0.504604 / den
    # = 0.495094; half = 1.96 sqrt(0.495 * 0.505 / 200 + 3.8416 / 160000) / den
    # = 1.96 sqrt(0.001273885) / den = 1.96 x 0.035692 / 1.019208 = 0.068638
    lo, hi = ev.wilson(99, 200)
    assert lo == pytest.approx(0.495094 - 0.068638, abs=2e-5)  # 0.426456
    assert hi == pytest.approx(0.495094 + 0.068638, abs=2e-5)  # 0.563732
    assert all(math.isnan(x) for x in ev.wilson(0, 0))
