"""Behaviour of whole episodes: each test fails when the behaviour it names breaks.

Expected values come from the road's geometry or from SUMO's truth, not from the
environment's own bookkeeping.
"""

from __future__ import annotations

import os
import threading
import time

import gymnasium as gym
import numpy as np
import pytest

import roundabout_env  # noqa: F401  (registers the ids)
from roundabout_env.envs.route import RING_KINDS


def _arc_position(pts: np.ndarray, xy: np.ndarray) -> float:
    """Arc length along the polyline ``pts`` of the point nearest ``xy``, m."""
    seg = np.diff(pts, axis=0)
    length = np.hypot(*seg.T)
    t = np.clip(np.einsum("ij,ij->i", xy - pts[:-1], seg) / np.maximum(length**2, 1e-12), 0, 1)
    near = pts[:-1] + t[:, None] * seg
    i = int(np.argmin(np.hypot(*(near - xy).T)))
    return float(np.concatenate([[0.0], np.cumsum(length)])[i] + t[i] * length[i])


def test_success_comes_20_m_into_the_exit() -> None:
    from agents.scripted import AGENTS

    env = gym.make("Roundabout-v0", obs_mode="truth", ego_route=(0, 3), warmup=20.0)
    agent = AGENTS["cautious"].for_env(env)
    road = env.unwrapped.road
    try:
        obs, info = env.reset(seed=5)
        agent.reset()
        route_xy = info["ego"].route_xy
        edges = road.od_routes()[(0, 3)]
        exit_start = _arc_position(route_xy, road.lanes[f"{edges[-1]}_0"].shape[0])
        for _ in range(120):
            obs, _, term, trunc, info = env.step(agent.act(obs, info))
            if term or trunc:
                break
    finally:
        env.close()
    assert info["is_success"] and term
    into_exit = _arc_position(route_xy, info["ego"].xy) - exit_start
    # 20 m of the front bumper is 17.5 of the centre; the step that crosses them drives at
    # most max_speed * decision_period = 7 m
    assert 17.5 - 1.0 <= into_exit <= 17.5 + 7.0 + 1.0, into_exit


def test_ego_features_follow_the_route_geometry() -> None:
    """Features 1-3 against the ego's own position on its route's centreline."""
    env = gym.make("Roundabout-v0", obs_mode="truth", ego_route=(0, 3), warmup=20.0)
    road = env.unwrapped.road
    edges = road.od_routes()[(0, 3)]
    try:
        obs, info = env.reset(seed=5)
        route_xy = info["ego"].route_xy
        ring = _arc_position(route_xy, road.lanes[f"{edges[0]}_0"].shape[-1])
        exit_start = _arc_position(route_xy, road.lanes[f"{edges[-1]}_0"].shape[0])
        assert obs[1] == pytest.approx(100.0)  # ego_start before the ring
        seen_ring = False
        for _ in range(60):
            s = _arc_position(route_xy, info["ego"].xy)
            # x, y is the centre, SUMO's positions the front bumper: within a car length
            assert obs[1] == pytest.approx(ring - s, abs=3.5)
            assert obs[2] == pytest.approx(exit_start - s, abs=3.5)
            on_ring = road.lanes[info["ego"].lane].kind in RING_KINDS
            assert obs[3] == float(on_ring)
            seen_ring |= on_ring
            obs, _, term, trunc, info = env.step(2 if info["ego_speed"] > 6.0 else 3)
            if term or trunc:
                break
        assert seen_ring
    finally:
        env.close()


def test_measured_speed_follows_sumo() -> None:
    """Without noise, a measured speed is the distance over the last decision period."""
    env = gym.make("Roundabout-v0", obs_mode="measured", warmup=60.0, xy_std=0.0,
                   heading_std=0.0, sensor_range=80.0)  # fmt: skip
    errors, speeds = [], []
    try:
        env.reset(seed=3)
        seen: set[str] = set()
        for _ in range(30):
            _, _, term, trunc, info = env.step(2)
            truth = env.unwrapped._states
            scene = info["predictions"]
            for i, car in enumerate(scene.ids):
                if car in seen:  # measured at the last decision too
                    errors.append(abs(scene.speed[i] - truth.speed[truth.index(car)]))
                    speeds.append(scene.speed[i])
            seen = set(scene.ids)
            if term or trunc:
                break
    finally:
        env.close()
    assert len(errors) > 50
    assert np.mean(speeds) > 3.0  # the traffic moves
    assert np.median(errors) < 0.5, np.median(errors)  # chords of curves, accelerations


def test_render_is_given_the_episode_time_not_sumo_time(monkeypatch: pytest.MonkeyPatch) -> None:
    """The frame's clock starts at the ego's insertion, not at SUMO's start (warm-up)."""
    env = gym.make("Roundabout-v0", render_mode="rgb_array", warmup=10.0)
    renderer = env.unwrapped._renderer
    times: list[float] = []

    def spy(states, percept, route, episode_time):  # type: ignore[no-untyped-def]
        times.append(episode_time)
        return np.zeros((2, 2, 3), np.uint8)

    monkeypatch.setattr(renderer, "render", spy)
    try:
        _, first = env.reset(seed=2)
        env.render()
        for _ in range(2):
            _, _, term, trunc, info = env.step(2)
            assert not (term or trunc)
        env.render()
    finally:
        env.close()
    period = env.unwrapped.config.decision_period
    assert period == 0.5  # the documented default: two decisions are 1.0 s
    assert first["time"] >= 10.0  # SUMO's clock includes the 10 s warm-up
    assert times[0] == pytest.approx(0.0)
    assert times[1] == pytest.approx(2 * 0.5)
    assert times[1] == pytest.approx(info["time"] - first["time"])
    assert times[1] != pytest.approx(info["time"])


SEEDS = range(20)


def test_scripted_predictive_agent_passes_fixed_seeds_without_a_collision() -> None:
    """Regression: ``scripted-predictive`` in ``predicted`` mode, 20 seeds (about 15 s)."""
    from agents.evaluate import agent_spec, run_episodes

    start = time.perf_counter()
    results = run_episodes(agent_spec("scripted-predictive"), SEEDS)
    took = time.perf_counter() - start
    outcomes = [r.outcome for r in results]
    assert "collision" not in outcomes, outcomes
    assert outcomes.count("success") >= len(SEEDS) - 1, outcomes
    assert took < 60.0, took


def _sumo_children() -> int:
    """Processes of this one whose command line names sumo (traci's servers)."""
    me, count = str(os.getpid()), 0
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/stat") as f:
                ppid = f.read().rsplit(")", 1)[1].split()[1]
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                cmd = f.read()
        except OSError:
            continue
        count += int(ppid == me and b"sumo" in cmd)
    return count


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


@pytest.mark.parametrize(("backend", "resets"), [("libsumo", 100), ("process", 50), ("traci", 5)])
def test_soak_resets_leak_no_file_thread_process_or_memory(backend: str, resets: int) -> None:
    """100 resets over libsumo (about 3 s), 50 in a helper process, 5 over traci (1.5 s each)."""
    env = gym.make("Roundabout-v0", warmup=2.0, obs_mode="predicted", backend=backend)
    try:
        for i in range(5):  # caches and imports settle first
            env.reset(seed=i)
            env.step(2)
        sumo0 = _sumo_children()  # this env's, and any an earlier test left running
        files0 = len(os.listdir(f"/proc/{os.getpid()}/fd"))
        threads0, rss0 = threading.active_count(), _rss_mb()
        for i in range(resets):
            env.reset(seed=i)
            env.step(2)
            assert _sumo_children() <= sumo0
        assert len(os.listdir(f"/proc/{os.getpid()}/fd")) <= files0 + 2
        assert threading.active_count() <= threads0
        assert _rss_mb() - rss0 < 50.0, _rss_mb() - rss0
    finally:
        env.close()
    assert _sumo_children() <= sumo0 - (backend == "traci")
