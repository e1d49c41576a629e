"""Frames people can use: the ego in every frame, and ``human`` mode on a headless machine."""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from matplotlib.colors import to_rgb

import roundabout_env  # noqa: F401 - registers the ids
from roundabout_env.envs import render
from roundabout_env.envs.legend import EGO_COLOUR
from roundabout_env.envs.render import DPI, MAX_HALF_VIEW, SIZE_IN, TITLE_IN, box, view
from roundabout_env.envs.traffic import EGO

ENV_IDS = ["Roundabout-v0", "RoundaboutTwoLane-v0", "RoundaboutThreeArm-v0", "RoundaboutRandom-v0"]


def _ego(env: gym.Env[Any, Any]) -> tuple[np.ndarray, float]:
    """The ego's position and heading in the states render() draws."""
    states = env.unwrapped._states
    assert states is not None and EGO in states.ids
    e = states.index(EGO)
    return states.xy[e], float(states.heading[e])


def _inside(limits: tuple[float, ...], xy: np.ndarray, heading: float, margin: float) -> bool:
    """Whether the ego's whole body, ``margin`` m in from the edges, lies in ``limits``."""
    x0, x1, y0, y1 = limits
    corners = box(xy, heading)
    return bool(
        np.all(corners[:, 0] >= x0 + margin)
        and np.all(corners[:, 0] <= x1 - margin)
        and np.all(corners[:, 1] >= y0 + margin)
        and np.all(corners[:, 1] <= y1 - margin)
    )


def _limits(road: Any, xy: np.ndarray) -> tuple[float, float, float, float]:
    (cx, cy), half = view(road, xy)
    return cx - half, cx + half, cy - half, cy + half


def test_the_view_holds_the_ego_anywhere_and_the_ring_ahead_of_it() -> None:
    env = gym.make("Roundabout-v0")
    try:
        road = env.unwrapped.road
    finally:
        env.close()
    centre, radius = np.asarray(road.centre), road.ring_radius
    ring_seen = radius + 2 * MAX_HALF_VIEW - render.RING_AHEAD - render.BEHIND
    for gap in np.linspace(0.0, 400.0, 81):  # on the ring, on any approach, far out on a net
        for angle in np.linspace(-np.pi, np.pi, 24, endpoint=False):
            way = np.array([np.cos(angle), np.sin(angle)])
            xy = centre + gap * way
            limits = _limits(road, xy)
            for heading in np.linspace(0.0, np.pi, 6, endpoint=False):
                assert _inside(limits, xy, heading, margin=5.0), (gap, angle, heading)
            if radius < gap <= ring_seen:  # the ring's near side is in view, with the ego
                near_side = centre + (radius - 1.0) * way
                assert _inside(limits, near_side, angle, margin=0.0), (gap, angle)
    for gap in (150.0, 300.0, 600.0):  # far out, the view stays a view, not the whole net
        assert render.view(road, centre + np.array([gap, 0.0]))[1] <= MAX_HALF_VIEW


def _episode(env: gym.Env[Any, Any], seed: int, forward: bool) -> tuple[int, float]:
    """One episode of a random agent (``forward``: keep speed or accelerate at random).

    Checks that the ego is in the view of every frame (from the states render() draws)
    and, on the first, every tenth and the last frame, in the limits of the drawn map.
    Returns the steps and the ego's nearest approach to the ring centre, m.
    """
    rng = np.random.default_rng(seed)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    road = env.unwrapped.road
    nearest, n, done = np.inf, 0, False
    while True:
        xy, heading = _ego(env)
        nearest = min(nearest, float(np.hypot(*(xy - road.centre))))
        assert _inside(_limits(road, xy), xy, heading, margin=1.0), (n, xy)
        if n % 10 == 0 or done:
            frame = env.render()
            assert frame is not None and frame.shape == (768, 640, 3)
            limits = env.unwrapped._renderer.limits
            assert limits == pytest.approx(_limits(road, xy)), n  # the drawn map is view()'s
            assert _inside(limits, xy, heading, margin=1.0), (n, xy, limits)
        if done:
            return n, nearest
        action = int(rng.integers(2, 4)) if forward else env.action_space.sample()
        _, _, terminated, truncated, _ = env.step(action)
        n, done = n + 1, terminated or truncated


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_frame_of_random_episodes_shows_the_ego(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array", warmup=5.0, max_episode_steps=25)
    try:  # a random agent brakes more than it accelerates: it stays near its start
        for seed in (0, 1):
            assert _episode(env, seed, forward=False)[0] == 25
    finally:
        env.close()
    env = gym.make(env_id, render_mode="rgb_array", warmup=5.0)
    try:  # onto the ring and out along an exit, to the end of the episode
        steps, nearest = _episode(env, 3, forward=True)
        assert nearest < env.unwrapped.road.ring_radius + 2.0, (steps, nearest)
    finally:
        env.close()


class _Frames(gym.Wrapper[Any, Any, Any, Any]):
    """Keeps, for every frame render() returns, the ego's pose and the map's limits."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.frames: list[tuple[np.ndarray, np.ndarray, float, tuple[float, ...]]] = []

    def render(self) -> Any:
        frame = self.env.render()
        xy, heading = _ego(self.env)
        self.frames.append((frame, xy.copy(), heading, self.env.unwrapped._renderer.limits))
        return frame


def test_record_video_of_an_episode_shows_the_ego_in_every_frame(tmp_path: Path) -> None:
    from imageio_ffmpeg import count_frames_and_secs

    inner = _Frames(gym.make("RoundaboutRandom-v0", render_mode="rgb_array", warmup=5.0))
    env = gym.wrappers.RecordVideo(
        inner, str(tmp_path / "videos"), episode_trigger=lambda _: True, disable_logger=True
    )
    rng = np.random.default_rng(0)
    try:
        env.reset(seed=4)
        steps = 0
        while True:
            _, _, terminated, truncated, _ = env.step(int(rng.integers(2, 4)))
            steps += 1
            if terminated or truncated:
                break
    finally:
        env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    assert video.stat().st_size > 0
    assert len(inner.frames) == steps + 1  # the reset's frame and one a step
    assert count_frames_and_secs(str(video))[0] == steps + 1
    ego = np.array(to_rgb(EGO_COLOUR)) * 255
    top = TITLE_IN * DPI  # the map's top row; the map is SIZE_IN * DPI pixels square
    for i, (frame, xy, heading, limits) in enumerate(inner.frames):
        assert _inside(limits, xy, heading, margin=1.0), (i, xy, limits)
        x0, x1, y0, y1 = limits  # the ego's centre in pixels, and the colour there
        col = int((xy[0] - x0) / (x1 - x0) * SIZE_IN * DPI)
        row = int(top + (y1 - xy[1]) / (y1 - y0) * SIZE_IN * DPI)
        patch = frame[row - 1 : row + 2, col - 1 : col + 2].reshape(-1, 3).astype(float)
        assert np.abs(patch - ego).max() < 12, (i, row, col, patch)


# ----------------------------------------------------------------------- human mode


def _human_frames(
    monkeypatch: pytest.MonkeyPatch, wait: bool = True
) -> tuple[list[float], float, list[str]]:
    """Make a human-mode env, reset it and take 3 steps (each a frame).

    Returns plt.pause's intervals (``wait``: it also waits them), the seconds of the 3
    steps, and the warnings about human mode.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pauses: list[float] = []
    real_pause = plt.pause
    monkeypatch.setattr(plt, "pause", lambda s: (pauses.append(s), wait and real_pause(s)))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make("Roundabout-v0", render_mode="human", warmup=5.0)
        try:
            env.reset(seed=0)
            t0 = time.perf_counter()
            for _ in range(3):
                env.step(2)
            seconds = time.perf_counter() - t0
            assert env.unwrapped._window.axes[0].patches  # drawn, if not shown
        finally:
            env.close()
    said = [str(w.message) for w in caught if "render_mode='human'" in str(w.message)]
    return pauses, seconds, said


def test_human_mode_without_a_display_warns_once_and_does_not_wait(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(render.sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.warns(UserWarning, match="DISPLAY"):  # at once: when the env is made
        gym.make("Roundabout-v0", render_mode="human", warmup=5.0).close()
    pauses, seconds, said = _human_frames(monkeypatch)
    assert len(said) == 1, said
    assert "no display" in said[0] and "rgb_array" in said[0] and "RecordVideo" in said[0]
    assert pauses == [] and seconds < 1.0  # 3 frames at 2 fps would sleep 1.5 s


def test_human_mode_with_a_non_interactive_backend_warns_once_and_does_not_wait(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("DISPLAY", ":0")  # a display, but Agg never opens a window
    pauses, seconds, said = _human_frames(monkeypatch)
    assert len(said) == 1, said
    assert "'agg'" in said[0].lower() and "non-interactive" in said[0] and "RecordVideo" in said[0]
    assert pauses == [] and seconds < 1.0


def test_human_mode_that_can_show_frames_waits_for_each_and_says_nothing(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(render, "non_interactive", lambda fig: None)  # as if a GUI backend
    pauses, _, said = _human_frames(monkeypatch, wait=False)
    assert said == []
    assert pauses == [0.5] * 4  # the reset's frame and one a step, at render_fps 2
