"""``RoundaboutRandom-v0``: a generated roundabout per episode, deterministic per seed, cached.

(Its gymnasium and SB3 checkers run with every other id in tests/test_env.py.)
"""

from __future__ import annotations

import math
import re
import threading
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.seeding import np_random

import roundabout_env  # noqa: F401  (registers the ids)
from predictor.roadmap import load_sumo_net, wrap_arm_angle
from roundabout_env.config import ConfigError
from roundabout_env.scenarios import generated
from roundabout_env.scenarios.generated import RoundaboutDistribution, cached_scenario


def drawn_by_reset(seed: int) -> generated.GeneratedRoundabout:
    """What reset(seed=seed) draws: the distribution's draw from gymnasium's seeded rng."""
    return RoundaboutDistribution().draw(np_random(seed)[0])


def test_100_seeds_draw_100_geometries_within_the_documented_distribution() -> None:
    drawn = [drawn_by_reset(seed) for seed in range(100)]
    assert len({d.key for d in drawn}) == 100
    assert len({(d.radius, d.arm_angles) for d in drawn}) == 100  # the geometry itself
    assert {len(d.arm_angles) for d in drawn} == {3, 4, 5, 6}
    assert {d.ring_lanes for d in drawn} == {1, 2}
    for d in drawn:
        assert 16.0 <= d.radius <= 40.0
        assert d.ring_lanes == 1 or d.radius >= 24.0
        gaps = np.diff(np.radians([*d.arm_angles, d.arm_angles[0] + 360.0]))
        assert np.all(gaps * d.radius >= 22.0 - 0.05)  # arc between arms, m (0.1 deg rounding)
        assert 130.0 <= d.approach_length <= 200.0
        assert 6.0 <= d.ring_speed <= 11.1
        # v = sqrt(a r) with a in [1.8, 2.6] m/s^2, unless clipped to [6, 11.1] m/s
        a = d.ring_speed**2 / d.radius
        assert (1.8 - 0.01 <= a <= 2.6 + 0.01) or d.ring_speed in (6.0, 11.1)
        assert 0.0 <= d.truck_share <= 0.12 and 0.7 <= d.demand_scale <= 1.3
    # a ring of 16 m fits at most 4 arms 22 m apart (2 pi 16 / 22 = 4.6)
    small = RoundaboutDistribution(radius=(16.0, 16.0), arms=(3, 6))
    rng = np.random.default_rng(0)
    assert max(len(small.draw(rng).arm_angles) for _ in range(200)) == 4


def test_a_drawn_roundabout_builds_into_the_net_it_describes(tmp_path: Path) -> None:
    by_arms: dict[int, generated.GeneratedRoundabout] = {}
    seed = 0
    while len(by_arms) < 4 or not any(d.ring_lanes == 2 for d in by_arms.values()):
        d = drawn_by_reset(seed)
        if len(d.arm_angles) not in by_arms or (d.ring_lanes == 2 and len(by_arms) == 4):
            by_arms[len(d.arm_angles)] = d
        seed += 1
    for d in by_arms.values():
        road = load_sumo_net(cached_scenario(d, tmp_path) / f"{d.key}.net.xml")
        # the description lists the arms in the order of their numbers, in [-180, 180)
        listed = d.spec().description.split(" arms at ")[1].split(" deg")[0].split(", ")
        assert [float(a) for a in listed] == pytest.approx(
            [math.degrees(a.angle) for a in road.arms], abs=1.0
        )
        assert len(road.arms) == len(d.arm_angles)
        assert len(road.ring_lane_radii) == d.ring_lanes
        assert road.ring_radius == pytest.approx(d.radius, abs=0.3)
        want = sorted(wrap_arm_angle(math.radians(a)) for a in d.arm_angles)
        got = [a.angle for a in road.arms]
        assert np.allclose(got, want, atol=math.radians(1.0))
        assert len(road.od_routes()) == len(d.arm_angles) * (len(d.arm_angles) - 1)
        ring = [lane for lane in road.lanes.values() if lane.kind == "ring"]
        assert {round(lane.speed, 2) for lane in ring} == {d.ring_speed}
        routes = (cached_scenario(d, tmp_path) / f"{d.key}.medium.rou.xml").read_text()
        assert ('id="truck"' in routes) == (d.truck_share > 0)
        # the inflow of the paper's four arms at medium density (300 veh/h each), shared
        # by the arms, times the drawn scale: Poisson flows of rate exp(r) per second
        rates = [float(r) for r in re.findall(r'period="exp\(([0-9.e-]+)\)"', routes)]
        assert len(rates) == len(d.arm_angles) * (len(d.arm_angles) - 1)
        assert 3600.0 * sum(rates) == pytest.approx(4 * 300.0 * d.demand_scale, rel=1e-4)


def test_the_cache_builds_once_and_survives_a_killed_build(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    d = drawn_by_reset(7)
    folder = cached_scenario(d, tmp_path)
    assert (folder / "done").is_file() and (folder / f"{d.key}.net.xml").is_file()

    def no_build(*args: object, **kwargs: object) -> None:
        raise AssertionError("built again")

    monkeypatch.setattr(generated, "build_net", no_build)
    assert cached_scenario(d, tmp_path) == folder  # a hit: nothing built
    monkeypatch.undo()
    # a folder without its 'done' mark (a build killed mid-way) is built again
    (folder / "done").unlink()
    (folder / f"{d.key}.net.xml").write_text("half")
    assert cached_scenario(d, tmp_path) == folder
    assert load_sumo_net(folder / f"{d.key}.net.xml").arms
    # two builders of one roundabout at once: both get the one complete folder
    other = drawn_by_reset(8)
    out: list[Path] = []
    threads = [
        threading.Thread(target=lambda: out.append(cached_scenario(other, tmp_path)))
        for _ in range(2)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert out[0] == out[1] and (out[0] / "done").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([d.key, other.key])


def test_reset_is_deterministic_per_seed_and_draws_per_episode() -> None:
    env = gym.make("RoundaboutRandom-v0", warmup=20.0)
    twin = gym.make("RoundaboutRandom-v0", warmup=20.0)
    try:
        u = env.unwrapped
        names = []
        for seed in (3, 4, 3):
            obs, info = env.reset(seed=seed)
            assert u.scenario.name == drawn_by_reset(seed).key
            names.append(u.scenario.name)
        assert names[0] == names[2] != names[1]
        # the same seed in another env: the same roundabout, route and observations
        obs_twin, info_twin = twin.reset(seed=3)
        assert twin.unwrapped.scenario.name == names[0]
        assert info_twin["route"] == info["route"] and np.array_equal(obs_twin, obs)
        for _ in range(5):
            a = env.step(2)
            b = twin.step(2)
            assert np.array_equal(a[0], b[0]) and a[1] == b[1]
        # an unseeded reset draws the next roundabout of the stream, and it was built
        # ahead, in the background, while the episode ran
        t = twin.unwrapped
        assert t._ahead is not None
        upcoming, thread, built = t._ahead
        thread.join()
        twin.reset()
        assert t.scenario.name == upcoming and t._current is built[0]  # the one built ahead
        env.reset()
        assert u.scenario.name == t.scenario.name
    finally:
        env.close()
        twin.close()


def test_random_options_are_checked() -> None:
    cases = [
        ({"ego_route": (0, 1)}, "cannot be given with scenario='random'"),
        ({"ego_start": 150.0}, "shortest generated approach (130.0 m"),
        ({"random_roundabout": {"radius": (5, 9)}}, "rings under 10 m"),
        ({"random_roundabout": {"arms": (3, 9)}}, "'arms'"),
        ({"random_roundabout": {"lanes": 2}}, "unknown random_roundabout field(s) ['lanes']"),
        ({"random_roundabout": {"radius": (16, 16), "arms": (5, 6)}}, "do not fit"),
    ]
    for options, message in cases:
        with pytest.raises(ConfigError) as err:
            gym.make("RoundaboutRandom-v0", **options)
        assert message in str(err.value), (options, str(err.value))
    env = gym.make("RoundaboutRandom-v0")
    with pytest.raises(RuntimeError, match="call reset"):
        _ = env.unwrapped.road
    env.close()


def test_a_narrowed_distribution_is_what_is_drawn() -> None:
    env = gym.make(
        "RoundaboutRandom-v0",
        warmup=10.0,
        random_roundabout={"radius": 30, "arms": [5, 5], "two_lane_probability": 1.0},
        render_mode="rgb_array",
    )
    try:
        env.reset(seed=0)
        road = env.unwrapped.road
        assert len(road.arms) == 5 and len(road.ring_lane_radii) == 2
        assert road.ring_radius == pytest.approx(30.0, abs=0.3)
        frame = env.render()
        assert frame.shape == (768, 640, 3)
    finally:
        env.close()
