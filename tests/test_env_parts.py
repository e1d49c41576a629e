"""Unit tests of the environment's parts, against values worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roundabout_env.config import RewardWeights, RoundaboutConfig
from roundabout_env.envs.actions import ActionDecoder
from roundabout_env.envs.decision import NEVER, decision_features, go_time, reach_time
from roundabout_env.envs.observation import NEIGHBOUR_FEATURES, ObservationEncoder
from roundabout_env.envs.perception import MeasuredPerception, Perception
from roundabout_env.envs.rewards import SUCCESS_DISTANCE, reached_exit, reward_terms, terminated
from roundabout_env.envs.ttc import time_to_collision
from roundabout_env.scene import Scene
from roundabout_env.sumo_adapter import VehicleStates

# ----------------------------------------------------------------------------- TTC


def test_ttc_head_on_is_when_the_front_bumpers_meet() -> None:
    # centres 50 m apart closing at 10 + 10 m/s; boxes touch at 5 m apart: (50 - 5) / 20
    ttc = time_to_collision([0, 0], 0.0, 10.0, [[50, 0]], [math.pi], [10.0])
    assert ttc == pytest.approx(2.25)
    # 1 m to the side the 1.8 m wide boxes still overlap; 2 m to the side they pass
    assert time_to_collision([0, 0], 0.0, 10.0, [[50, 1.0]], [math.pi], [10.0]) == pytest.approx(
        2.25
    )
    assert time_to_collision([0, 0], 0.0, 10.0, [[50, 2.0]], [math.pi], [10.0]) == math.inf


def test_ttc_is_the_soonest_car_and_respects_the_horizon() -> None:
    # a car 30 m ahead standing (ego at 10 m/s: (30 - 5) / 10 = 2.5 s), one 15 m ahead
    # at 5 m/s ((15 - 5) / 5 = 2 s): the sooner one
    xy, heading, speed = [[30, 0], [15, 0]], [0.0, 0.0], [0.0, 5.0]
    assert time_to_collision([0, 0], 0.0, 10.0, xy, heading, speed) == pytest.approx(2.0)
    # 80 m ahead, standing: 7.5 s, beyond the default 5 s, within a 10 s horizon
    assert time_to_collision([0, 0], 0.0, 10.0, [[80, 0]], [0.0], [0.0]) == math.inf
    far = time_to_collision([0, 0], 0.0, 10.0, [[80, 0]], [0.0], [0.0], horizon=10.0)
    assert far == pytest.approx(7.5)
    assert time_to_collision([0, 0], 0.0, 10.0, np.zeros((0, 2)), [], []) == math.inf


def test_ttc_in_a_rotated_frame_is_the_same() -> None:
    # the head-on case turned by 60 degrees about (3, -4)
    a = math.radians(60.0)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    ego, other = rot @ [0.0, 0.0] + [3, -4], rot @ [50.0, 0.5] + [3, -4]
    ttc = time_to_collision(ego, a, 10.0, [other], [a + math.pi], [10.0])
    assert ttc == pytest.approx(2.25)


# ------------------------------------------------------------------------ encoder


def _scene() -> Scene:
    times = 0.1 * np.arange(1, 31)  # 3 s at 0.1 s
    a_mean = np.array([10.0, 25.0]) + times[:, None] * [0.0, 4.0]  # A drives north at 4 m/s
    b_mean = np.array([0.0, 5.0]) + times[:, None] * [0.0, 0.0]
    return Scene(
        ids=("A", "B"),
        xy=np.array([[10.0, 25.0], [0.0, 5.0]]),
        heading=np.array([math.pi / 2, math.pi]),
        speed=np.array([4.0, 0.0]),
        std=np.array([[0.3, 0.4], [0.5, 0.6]]),
        merge_probability=np.array([0.2, 0.9]),
        times=times,
        hypotheses=((("a", 0.7, a_mean), ("other", 0.3, a_mean * 0)), (("b", 1.0, b_mean),)),
    )


def test_encoder_rows_are_the_nearest_cars_in_the_ego_frame() -> None:
    # the ego at (10, 5) heading north: x ahead is +y of the world, y left is -x
    enc = ObservationEncoder(neighbours=3, horizon=3.0, obs_format="box")
    ego_features = np.array([7.0, 50.0, 90.0, 0.0, 2.0])
    obs = enc.encode(ego_features, np.array([10.0, 5.0]), math.pi / 2, _scene())
    assert obs.shape == (5 + 3 * NEIGHBOUR_FEATURES,) and obs.dtype == np.float32
    np.testing.assert_array_equal(obs[:5], ego_features)
    rows = obs[5:].reshape(3, NEIGHBOUR_FEATURES)
    # B (10 m away, to the left, facing west = left of the ego) comes first
    b_row = [1, 0, 10, 0, 1, 0.0, 0.5, 0.6, 0.9, 0, 10, 0, 10, 0, 10]
    # A: 20 m ahead, same heading, 4 m/s; its most likely hypothesis 4, 8, 12 m further on
    a_row = [1, 20, 0, 1, 0, 4.0, 0.3, 0.4, 0.2, 24, 0, 28, 0, 32, 0]
    np.testing.assert_allclose(rows[0], b_row, atol=1e-5)
    np.testing.assert_allclose(rows[1], a_row, atol=1e-5)
    np.testing.assert_array_equal(rows[2], 0.0)  # padding
    assert enc.space.contains(obs)


def test_decision_features_are_appended_to_the_ego_and_each_row() -> None:
    enc = ObservationEncoder(neighbours=3, horizon=3.0, obs_format="box", decision=True)
    ego_features = np.array([7.0, 50.0, 90.0, 0.0, 2.0])
    ego_extra, rows_extra = np.array([4.0, 5.0, -3.0]), np.array([[1.5, 0.7], [NEVER, 0.0]])
    obs = enc.encode(ego_features, np.array([10.0, 5.0]), math.pi / 2, _scene(),
                     (ego_extra, rows_extra))  # fmt: skip
    assert obs.shape == (8 + 3 * 17,) and enc.space.contains(obs)
    np.testing.assert_array_equal(obs[:8], [7.0, 50.0, 90.0, 0.0, 2.0, 4.0, 5.0, -3.0])
    rows = obs[8:].reshape(3, 17)
    # scene order A, B; B is the nearest and comes first, with its own decision columns
    np.testing.assert_allclose(rows[0, 15:], [NEVER, 0.0])
    np.testing.assert_allclose(rows[1, 15:], [1.5, 0.7])
    b_row = [1, 0, 10, 0, 1, 0.0, 0.5, 0.6, 0.9, 0, 10, 0, 10, 0, 10]
    np.testing.assert_allclose(rows[0, :15], b_row, atol=1e-5)
    np.testing.assert_array_equal(rows[2], 0.0)
    with pytest.raises(ValueError, match="decision features"):
        enc.encode(ego_features, np.array([10.0, 5.0]), math.pi / 2, _scene())


def test_go_plan_times_by_hand() -> None:
    # from rest at 2 m/s^2: 9 m in sqrt(2 * 9 / 2) = 3 s
    assert go_time(9.0, 0.0) == pytest.approx(3.0)
    # from rest, 50 m: 4.5 s to reach 9 m/s over 20.25 m, then 29.75 m at 9 m/s
    assert go_time(50.0, 0.0) == pytest.approx(4.5 + 29.75 / 9.0)
    # at 9 m/s already: 45 m in 5 s; faster than the plan's speed, it keeps its own
    assert go_time(45.0, 9.0) == pytest.approx(5.0)
    assert go_time(60.0, 12.0) == pytest.approx(5.0)
    # from 5 m/s, 9.75 m: 5 t + t^2 = 9.75 -> t = 1.5 s (before reaching 9 m/s at 2 s)
    assert go_time(9.75, 5.0) == pytest.approx(1.5)
    assert go_time(-3.0, 5.0) == 0.0 and go_time(0.0, 0.0) == 0.0
    assert go_time(500.0, 1.0) == NEVER  # capped


def test_reach_time_by_hand() -> None:
    times = 0.1 * np.arange(1, 31)
    point = np.array([0.0, 0.0])
    # 10 m before the point at 4 m/s: within 3.5 m once x > -3.5, after 1.625 s: 1.7 s sampled
    coming = np.column_stack([-10.0 + 4.0 * times, np.zeros(30)])
    assert reach_time(coming, times, point) == pytest.approx(1.7)
    # 20 m before at 5 m/s: still 5 m off at 3 s, closing at 5 m/s: 3 + (5 - 3.5) / 5
    far = np.column_stack([-20.0 + 5.0 * times, np.zeros(30)])
    assert reach_time(far, times, point) == pytest.approx(3.3)
    # going away, or passing by 5 m to the side and already moving off: never
    away = np.column_stack([5.0 + 4.0 * times, np.zeros(30)])
    assert reach_time(away, times, point) == NEVER
    beside = np.column_stack([-2.0 + 4.0 * times, np.full(30, 5.0)])
    assert reach_time(beside, times, point) == NEVER
    # in the conflict area already at the first forecast time: now
    there = np.column_stack([-1.0 + 0.0 * times, np.zeros(30)])
    assert reach_time(there, times, point) == 0.0
    # very slow from far: capped
    slow = np.column_stack([-100.0 + 1.0 * times, np.zeros(30)])
    assert reach_time(slow, times, point) == NEVER


def test_decision_features_sum_the_hypotheses_that_come_first() -> None:
    times = 0.1 * np.arange(1, 31)
    coming = np.column_stack([-10.0 + 4.0 * times, np.zeros(30)])  # reaches it at 1.7 s
    leaving = np.column_stack([-10.0 + 4.0 * times, -4.0 * times])  # turns away
    late = np.column_stack([-20.0 + 5.0 * times, np.zeros(30)])  # at 3.3 s
    scene = Scene(
        ids=("A", "B"),
        xy=np.array([[-10.0, 0.0], [-20.0, 0.0]]),
        heading=np.zeros(2),
        speed=np.array([4.0, 5.0]),
        std=np.zeros((2, 2)),
        merge_probability=np.zeros(2),
        times=times,
        hypotheses=((("leave", 0.6, leaving), ("stay", 0.4, coming)), (("stay", 1.0, late),)),
    )
    # the ego 9 m from its entry point, from rest: there in 3 s; its yield line 4 m nearer
    ego, rows = decision_features(scene, np.zeros(2), 5.0, 9.0, 0.0)
    # from rest the braking margin is the whole distance to the yield line
    np.testing.assert_allclose(ego, [go_time(5.0, 0.0), 3.0, 5.0])
    # A: its most likely hypothesis leaves (never), but 0.4 of it comes first
    np.testing.assert_allclose(rows[0], [NEVER, 0.4])
    # B comes at 3.3 s, after the ego
    np.testing.assert_allclose(rows[1], [3.3, 0.0])
    # from 20 m away at 9 m/s the ego is there at 2.2 s: A still first, B not
    ego, rows = decision_features(scene, np.zeros(2), 16.0, 20.0, 9.0)
    # 16 m to the yield line at 9 m/s: 81 / 5 = 16.2 m to stop at 2.5 m/s^2
    assert ego[2] == pytest.approx(16.0 - 16.2)
    np.testing.assert_allclose(rows[:, 1], [0.4, 0.0])
    # a car there at 2.5 s: the ego from rest reaches its yield line 4.84 m on at 2.2 s, but
    # its entry point 9 m on only at 3 s: the car comes first
    at = np.column_stack([-13.2 + 4.0 * times, np.zeros(30)])  # within 3.5 m from 2.5 s
    one = Scene(ids=("C",), xy=at[:1], heading=np.zeros(1), speed=np.array([4.0]),
                std=np.zeros((1, 2)), merge_probability=np.zeros(1), times=times,
                hypotheses=((("stay", 1.0, at),),))  # fmt: skip
    _, rows = decision_features(one, np.array([0.0, 0.0]), 4.84, 9.0, 0.0)
    assert go_time(4.84, 0.0) == pytest.approx(2.2) and rows[0, 0] == pytest.approx(2.5)
    assert rows[0, 1] == 1.0
    # past its yield line but not its entry point (on the entry connection) the gap is open
    # (3 m from 4 m/s: 4 t + t^2 = 3, t = 0.65 s, before either car: no one comes first)
    _, rows = decision_features(scene, np.zeros(2), -2.0, 3.0, 4.0)
    assert rows[0, 0] == NEVER and rows[1, 0] == pytest.approx(3.3)
    np.testing.assert_allclose(rows[:, 1], [0.0, 0.0])
    # once past its entry point the gap is taken: nobody comes first
    ego, rows = decision_features(scene, np.zeros(2), -6.0, -1.0, 8.0)
    np.testing.assert_allclose(ego, [0.0, 0.0, -6.0 - 64.0 / 5.0])
    np.testing.assert_array_equal(rows, [[NEVER, 0.0], [NEVER, 0.0]])


def test_encoder_keeps_k_clips_and_gives_dicts() -> None:
    enc = ObservationEncoder(neighbours=1, horizon=3.0, obs_format="dict")
    obs = enc.encode(np.array([5.0, 5000.0, -5000.0, 1.0, 0.0]), np.array([10.0, 5.0]),
                     math.pi / 2, _scene())  # fmt: skip
    assert set(obs) == {"ego", "neighbours"} and obs["neighbours"].shape == (1, 15)
    np.testing.assert_array_equal(obs["ego"], [5.0, 1000.0, -1000.0, 1.0, 0.0])
    assert obs["neighbours"][0, 2] == pytest.approx(10.0)  # B, the nearest, only
    assert enc.space.contains(obs)


# ------------------------------------------------------------------------ actions


def test_action_decoder_maps_actions_to_accelerations() -> None:
    d = ActionDecoder("discrete", max_accel=2.5, max_decel=6.0)
    assert [d.acceleration(a) for a in range(4)] == [-6.0, -3.0, 0.0, 2.5]
    assert d.acceleration(np.array(3)) == 2.5 and d.space.n == 4  # type: ignore[attr-defined]
    for bad in (4, -1, 1.5, True, "brake"):
        with pytest.raises(ValueError, match="action must be an int"):
            d.acceleration(bad)
    c = ActionDecoder("continuous", max_accel=2.5, max_decel=6.0)
    assert c.acceleration(np.array([1.0])) == 2.5 and c.acceleration([-0.5]) == -3.0
    assert c.acceleration(np.array([0.0], np.float32)) == 0.0
    for bad in (np.array([1.5]), np.array([np.nan]), np.zeros(2)):
        with pytest.raises(ValueError, match="action"):
            c.acceleration(bad)


# ------------------------------------------------------------------------ rewards


def test_reward_terms_by_hand() -> None:
    w = RewardWeights(progress=0.01, success=1.0, collision=-5.0, time=-0.02,
                      harsh_braking=-0.2, harsh_decel=4.0)  # fmt: skip
    t = reward_terms(w, driven=6.0, success=False, collided=True, period=0.5, accel=-6.0)
    assert t == pytest.approx({"progress": 0.06, "success": 0.0, "collision": -5.0,
                               "time": -0.01, "harsh_braking": -0.1})  # fmt: skip
    t = reward_terms(w, driven=3.0, success=True, collided=False, period=0.5, accel=-3.0)
    assert t == pytest.approx({"progress": 0.03, "success": 1.0, "collision": 0.0,
                               "time": -0.01, "harsh_braking": 0.0})  # fmt: skip
    # a term that is off prints as 0.0, not -0.0 (a negative weight times zero)
    assert str(t["collision"]) == "0.0" and str(t["harsh_braking"]) == "0.0"


def test_default_weights_penalise_a_collision_and_reward_success() -> None:
    w = RewardWeights()
    assert w.collision == -5.0 and w.success == 1.0  # the documented defaults


def test_success_is_20_m_into_the_exit_and_never_with_a_collision() -> None:
    assert SUCCESS_DISTANCE == 20.0
    assert not reached_exit(False, False, progress=119.9, to_exit=100.0)
    assert reached_exit(False, False, progress=120.0, to_exit=100.0)
    assert not reached_exit(False, True, progress=150.0, to_exit=100.0)
    assert reached_exit(True, False, progress=10.0, to_exit=100.0)  # SUMO took it off
    assert terminated(True, False) and terminated(False, True) and not terminated(False, False)


# --------------------------------------------------------------------- perception


def _states(t: float, xy: list, heading: list, speed: list) -> VehicleStates:
    n = len(xy)
    return VehicleStates(
        time=t, ids=("ego", *(f"c{i}" for i in range(n - 1))), xy=np.array(xy, float),
        heading=np.array(heading, float), speed=np.array(speed, float),
        lane=("nowhere",) * n, length=np.full(n, 5.0), lane_position=np.zeros(n),
    )  # fmt: skip


def test_measured_speed_is_the_distance_between_measurements_over_the_period() -> None:
    from predictor.roadmap import load_sumo_net
    from roundabout_env.scenarios import get_scenario

    cfg = RoundaboutConfig(obs_mode="measured", xy_std=0.0, heading_std=0.0)
    road = load_sumo_net(get_scenario("paper").net_file)
    p = MeasuredPerception(cfg, road)
    s0 = _states(0.0, [[0, 0], [20, 0], [0, 70]], [0, 0, 0], [5, 8, 8])  # c1 out of range
    p.reset(np.random.default_rng(0), s0)
    first = p.sense(s0).scene
    assert first.ids == ("c0",) and first.speed[0] == 0.0  # no earlier measurement
    s1 = _states(0.5, [[2.5, 0], [24, 3], [4, 70]], [0, 0, 0], [5, 8, 8])
    scene = p.sense(s1).scene
    # moved (4, 3) m, 5 m, in the decision period 0.5 s: 10 m/s
    assert scene.speed[0] == pytest.approx(5.0 / cfg.decision_period) == pytest.approx(10.0)
    np.testing.assert_allclose(scene.std, [[0.0, 0.0]])  # xy_std 0 here
    assert scene.merge_probability[0] == 0.5


def test_truth_perception_sees_the_cars_in_range_as_they_are() -> None:
    from predictor.roadmap import load_sumo_net
    from roundabout_env.scenarios import get_scenario

    cfg = RoundaboutConfig(sensor_range=50.0)
    p = Perception(cfg, load_sumo_net(get_scenario("paper").net_file))
    s = _states(3.0, [[0, 0], [30, 40], [30, 41]], [0, 1.0, 0], [5, 2, 8])
    p.reset(np.random.default_rng(0), s)
    scene = p.sense(s).scene
    assert scene.ids == ("c0",)  # 50 m away counts, 50.6 m does not
    assert scene.speed[0] == 2.0 and scene.heading[0] == 1.0
    ((_, prob, mean),) = scene.hypotheses[0]
    assert prob == 1.0
    np.testing.assert_allclose(mean[-1], [30 + 6 * math.cos(1.0), 40 + 6 * math.sin(1.0)])


def test_truth_perception_merge_flag_is_the_lanes_ground_truth_policy() -> None:
    from predictor.roadmap import load_sumo_net
    from roundabout_env.scenarios import get_scenario

    road = load_sumo_net(get_scenario("paper").net_file)
    # on the paper map an entry connection is a merge, a ring lane is lane keeping
    merge_lane, keep_lane = ":r0_0_0", "ring0_0"
    assert road.policy_of_lane(merge_lane) == "merge"
    assert road.policy_of_lane(keep_lane) == "lane_keep"
    p = Perception(RoundaboutConfig(sensor_range=50.0), road)
    s = _states(3.0, [[0, 0], [10, 0], [0, 10], [-10, 0]], [0, 0, 0, 0], [5, 5, 5, 5])
    s = VehicleStates(
        time=s.time, ids=s.ids, xy=s.xy, heading=s.heading, speed=s.speed,
        lane=("ring1_0", merge_lane, keep_lane, "not_a_lane"), length=s.length,
        lane_position=s.lane_position,
    )  # fmt: skip
    p.reset(np.random.default_rng(0), s)
    scene = p.sense(s).scene
    assert scene.ids == ("c0", "c1", "c2")
    # merge lane: certain merge; lane-keep lane and a lane off the map: no merge
    np.testing.assert_array_equal(scene.merge_probability, [1.0, 0.0, 0.0])


# -------------------------------------------------------------------------- route


def _paper_road():  # type: ignore[no-untyped-def]
    from predictor.roadmap import load_sumo_net
    from roundabout_env.scenarios import get_scenario

    return load_sumo_net(get_scenario("paper").net_file)


def test_ego_route_of_three_quarters_round_passes_two_exits() -> None:
    from roundabout_env.envs.route import EgoRoute

    road = _paper_road()
    edges = road.od_routes()[(0, 3)]
    route = EgoRoute.build(road, (0, 3), edges, ego_start=100.0)
    approach = road.lanes[f"{edges[0]}_0"]
    assert approach.length > 100.0 and route.to_ring == pytest.approx(100.0)
    assert route.start == pytest.approx(approach.length - 100.0)
    np.testing.assert_allclose(route.xy[0], approach.shape[0])
    np.testing.assert_allclose(route.xy[-1], road.lanes[f"{edges[-1]}_0"].shape[-1])
    # arms counter-clockwise, traffic counter-clockwise: 0 -> 3 passes exits 1 and 2
    assert route.exits_left(0.0) == 2.0 and len(route.exit_marks) == 2
    assert route.exits_left(route.exit_marks[0] + 0.1) == 1.0
    assert route.exits_left(route.to_exit) == 0.0
    assert route.to_ring < route.exit_marks[0] < route.exit_marks[1] < route.to_exit
    # the centreline's length from the start to the exit lane is the route distance
    seg = np.hypot(*np.diff(route.xy, axis=0).T)
    exit_start = road.lanes[f"{edges[-1]}_0"].shape[0]
    at = int(np.argmin(np.hypot(*(route.xy - exit_start).T)))
    assert seg[:at].sum() - route.start == pytest.approx(route.to_exit, abs=2.0)
    r = np.hypot(*(route.entry_point - road.centre))
    assert r == pytest.approx(road.ring_radius, abs=1.0)
    one = EgoRoute.build(road, (0, 1), road.od_routes()[(0, 1)], ego_start=100.0)
    assert one.exits_left(0.0) == 0.0


def test_ego_features_flag_the_ring() -> None:
    from roundabout_env.envs.route import EgoRoute

    road = _paper_road()
    edges = road.od_routes()[(0, 3)]
    route = EgoRoute.build(road, (0, 3), edges, ego_start=100.0)
    ring_lane = next(v for v in route.lanes if road.lanes[v].kind == "ring")
    f = route.ego_features(road, 7.0, ring_lane, progress=110.0)
    np.testing.assert_allclose(f, [7.0, -10.0, route.to_exit - 110.0, 1.0, 2.0])
    assert route.ego_features(road, 7.0, route.lanes[0], progress=0.0)[3] == 0.0


# ----------------------------------------------------------------------- renderer


def test_renderer_titles_the_episode_time_and_draws_95_percent_ellipses() -> None:
    from matplotlib.patches import Ellipse

    from roundabout_env.envs.perception import Percept
    from roundabout_env.envs.render import Renderer
    from roundabout_env.plotting import new_figure

    road = _paper_road()
    r = Renderer(road, "paper", "predicted", "rgb_array", 2, sensor_range=60.0)
    scene = _scene()
    scene = Scene(**{**vars(scene), "xy": scene.xy + road.centre})
    cov = np.array([np.diag([0.25, 0.25]), np.diag([0.04, 0.09])])
    states = _states(61.7, [np.add(road.centre, [0, -30]).tolist(), [0, 0]], [0, 0], [5, 0])
    fig = new_figure(8.0, 9.6, dpi=80)
    r.draw(fig, states, Percept(scene, cov), None, episode_time=1.5)
    assert fig._suptitle.get_text() == "paper, predicted observations: episode t = 1.5 s"
    ax = fig.axes[0]
    sizes = sorted(p.width for p in ax.patches if type(p) is Ellipse)  # not Circle
    # 95% of a 2-D Gaussian: semi-axes sqrt(5.991) std; the major axes of std 0.3 and 0.5 m
    assert sizes == pytest.approx([2 * math.sqrt(5.991) * 0.3, 2 * math.sqrt(5.991) * 0.5],
                                  rel=1e-3)  # fmt: skip
    texts = {t.get_text() for t in ax.texts}
    # A's two hypotheses are labelled with their probabilities, B's one is not
    assert {"0.70", "0.30", "20 m"} <= texts and "1.00" not in texts
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    for word in ("ego", "other cars", "lane keep", "merge", "95%", "probability", "ring"):
        assert any(word in label for label in labels), word


@pytest.mark.parametrize("env_id", ["Roundabout-v0", "RoundaboutTwoLane-v0",
                                    "RoundaboutThreeArm-v0"])  # fmt: skip
def test_first_frame_shows_the_ego(env_id: str) -> None:
    import gymnasium as gym

    import roundabout_env  # noqa: F401
    from roundabout_env.envs.render import EGO_COLOUR, view

    env = gym.make(env_id, render_mode="rgb_array", warmup=5.0)
    try:
        for seed in range(3):
            _, info = env.reset(seed=seed)
            road = env.unwrapped.road
            centre, half = view(road, info["ego"].xy)
            assert np.all(np.abs(info["ego"].xy - centre) < half - 5.0)
            # and the ring ahead of it: the ring's point nearest the ego is in view
            d = info["ego"].xy - road.centre
            ring = road.centre + d / np.hypot(*d) * road.ring_radius
            assert np.all(np.abs(ring - centre) < half - 5.0)
        frame = env.render()
        assert frame.shape == (768, 640, 3)
        blue = np.array([int(EGO_COLOUR[i : i + 2], 16) for i in (1, 3, 5)])
        assert (np.abs(frame.astype(int) - blue).sum(axis=2) < 10).sum() > 100  # its box
    finally:
        env.close()


def test_an_ego_that_cannot_be_inserted_is_a_user_error_naming_the_edge() -> None:
    from types import SimpleNamespace

    from roundabout_env.envs.traffic import insert_ego
    from roundabout_env.sumo_adapter import SumoStartError

    steps = []
    stuck = VehicleStates(
        time=0.0, ids=("car",), xy=np.zeros((1, 2)), heading=np.zeros(1), speed=np.zeros(1),
        lane=("arm_in_0",), length=np.full(1, 4.5), lane_position=np.full(1, 140.0),
    )  # fmt: skip

    class Jammed:
        config = SimpleNamespace(step_length=0.1)

        def add_ego(self, edges: tuple[str, ...], **kwargs: object) -> str:
            return "ego"

        def step(self) -> VehicleStates:
            steps.append(1)
            return stuck

    with pytest.raises(SumoStartError, match=r"edge 'arm_in' at 50 m within 10 s.*car at 140 m"):
        insert_ego(Jammed(), ("arm_in", "ring"), 50.0)  # type: ignore[arg-type]
    assert len(steps) == 101  # the insertion step and 100 more


def test_a_blocked_start_draws_the_traffic_again_and_gives_up_after_three(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A start that stays blocked: new traffic for the same route; three in all."""
    import gymnasium as gym

    import roundabout_env.envs.roundabout as module
    from roundabout_env.envs.traffic import EgoStartBlockedError

    seeds: list[int] = []
    sims: list[object] = []
    closed: list[object] = []
    real_start, real_insert = module.start_traffic, module.insert_ego

    def start(scenario: object, cfg: object, seed: int) -> object:
        seeds.append(seed)
        sim = real_start(scenario, cfg, seed)  # type: ignore[arg-type]
        real_close = sim.close

        def close() -> None:
            closed.append(sim)
            real_close()

        sim.close = close  # type: ignore[method-assign]
        sims.append(sim)
        return sim

    monkeypatch.setattr(module, "start_traffic", start)
    env = gym.make("Roundabout-v0", obs_mode="truth", warmup=5.0)
    try:
        env.reset(seed=3)
        free, route = list(seeds), env.unwrapped._route.edges
        blocked = {"left": 1}

        def insert(sim: object, edges: tuple[str, ...], at: float) -> object:
            if blocked["left"]:
                blocked["left"] -= 1
                raise EgoStartBlockedError("blocked")
            return real_insert(sim, edges, at)  # type: ignore[arg-type]

        monkeypatch.setattr(module, "insert_ego", insert)
        seeds.clear()
        sims.clear()
        closed.clear()
        env.reset(seed=3)
        # the seed's own traffic first, then another draw, and the episode runs
        assert len(seeds) == 2 and seeds[0] == free[0] and seeds[1] != seeds[0]
        # on the same route, the blocked draw's SUMO closed and the new one kept
        assert env.unwrapped._route.edges == route
        assert closed[-1] is sims[0] and sims[1] not in closed
        env.step(2)
        blocked["left"] = 3
        seeds.clear()
        sims.clear()
        closed.clear()
        with pytest.raises(EgoStartBlockedError, match="3 traffic draws tried"):
            env.reset(seed=3)
        # each draw's SUMO closed (the episode before's too), none left behind
        assert len(seeds) == 3 and all(sim in closed for sim in sims)
        assert env.unwrapped._sim is None
    finally:
        env.close()


# ------------------------------------------------------------------ turn indicators


def _ring_of_cars(
    n: int, t: float, code: int | list[int] = 1, radius: float = 20.0
) -> VehicleStates:
    """The ego at the origin and ``n`` cars ``c0``.. on a circle about it, showing ``code``."""
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    xy = np.vstack([[0.0, 0.0], np.column_stack([radius * np.cos(a), radius * np.sin(a)])])
    codes = np.concatenate([[0], np.broadcast_to(np.asarray(code), (n,))]).astype(np.int8)
    return VehicleStates(
        time=t, ids=("ego", *(f"c{i}" for i in range(n))), xy=xy, heading=np.zeros(n + 1),
        speed=np.full(n + 1, 5.0), lane=("nowhere",) * (n + 1), length=np.full(n + 1, 5.0),
        lane_position=np.zeros(n + 1), indicator=codes,
    )  # fmt: skip


def _binomial_bounds(n: int, p: float) -> tuple[float, float]:
    """Counts outside these have probability below 1e-6 (either side) for Binomial(n, p)."""
    from scipy.stats import binom

    lo, hi = binom.interval(1.0 - 2e-6, n, p)
    return float(lo), float(hi)


def test_indicator_options_default_to_the_models_and_are_validated() -> None:
    from predictor.indicators import IndicatorModel
    from roundabout_env.config import ConfigError

    cfg = RoundaboutConfig()
    d = IndicatorModel()
    assert (cfg.indicator_compliance, cfg.indicator_miss, cfg.indicator_false) == (
        d.compliance, d.miss_rate, d.false_rate)  # fmt: skip
    assert cfg.indicator_model == d
    model = RoundaboutConfig.from_options({"indicator_miss": 0.1}).indicator_model
    assert model == IndicatorModel(miss_rate=0.1)
    for name in ("indicator_compliance", "indicator_miss", "indicator_false"):
        for bad in (1.5, -0.01, math.nan, True, "often"):
            with pytest.raises(ConfigError, match=f"option '{name}' must be a probability"):
                RoundaboutConfig.from_options({name: bad})
    assert RoundaboutConfig(indicator_compliance=0, indicator_false=1).indicator_false == 1


def test_scene_indicators_default_to_none_and_must_match_the_cars() -> None:
    scene = _scene()
    np.testing.assert_array_equal(scene.indicator, [0, 0])
    assert scene.indicator.dtype == np.int8
    with pytest.raises(ValueError, match=r"indicator has shape \(1,\), expected \(2,\)"):
        Scene(**{**vars(scene), "indicator": np.array([1], np.int8)})


def test_truth_perception_sees_sumos_indicators() -> None:
    cfg = RoundaboutConfig(sensor_range=50.0, indicator_compliance=0.0, indicator_false=1.0)
    p = Perception(cfg, _paper_road())
    s = _ring_of_cars(6, 1.0, code=[0, 1, 2, 1, 0, 2])
    p.reset(np.random.default_rng(0), s)
    scene = p.sense(s).scene
    assert scene.ids == tuple(f"c{i}" for i in range(6))
    np.testing.assert_array_equal(scene.indicator, [0, 1, 2, 1, 0, 2])  # no sensing model


def test_measured_perception_draws_compliance_once_per_driver_and_episode() -> None:
    cfg = RoundaboutConfig(obs_mode="measured", indicator_compliance=0.4, indicator_miss=0.0,
                           indicator_false=0.0)  # fmt: skip
    p = MeasuredPerception(cfg, _paper_road())
    n = 300
    p.reset(np.random.default_rng(5), _ring_of_cars(n, 0.0))
    frames = np.array([p.sense(_ring_of_cars(n, 0.5 * k)).scene.indicator for k in range(8)])
    # every car shows right: a complying driver is seen so in every frame, the others never
    lit = frames[0] == 1
    assert np.all(frames == frames[0]) and set(np.unique(frames)) == {0, 1}
    lo, hi = _binomial_bounds(n, 0.4)
    assert lo <= lit.sum() <= hi
    # a driver out of sight and back keeps its draw; a new episode draws again
    p.sense(_ring_of_cars(n, 4.0, radius=70.0))  # all out of range
    np.testing.assert_array_equal(p.sense(_ring_of_cars(n, 4.5)).scene.indicator, frames[0])
    p.reset(np.random.default_rng(6), _ring_of_cars(n, 0.0))
    assert not np.array_equal(p.sense(_ring_of_cars(n, 0.0)).scene.indicator, frames[0])


def test_measured_perception_detects_with_the_configured_rates() -> None:
    cfg = RoundaboutConfig(obs_mode="measured", indicator_compliance=1.0, indicator_miss=0.25,
                           indicator_false=0.05)  # fmt: skip
    p = MeasuredPerception(cfg, _paper_road())
    n, k = 200, 20
    p.reset(np.random.default_rng(1), _ring_of_cars(n, 0.0))
    right = np.array([p.sense(_ring_of_cars(n, 0.5 * j, code=1)).scene.indicator
                      for j in range(k)])  # fmt: skip
    assert set(np.unique(right)) <= {0, 1}
    lo, hi = _binomial_bounds(n * k, 0.25)
    assert lo <= np.sum(right == 0) <= hi
    dark = np.array([p.sense(_ring_of_cars(n, 10 + 0.5 * j, code=0)).scene.indicator
                     for j in range(k)])  # fmt: skip
    lo, hi = _binomial_bounds(n * k, 0.05)
    assert lo <= np.sum(dark != 0) <= hi
    lo, hi = _binomial_bounds(int(np.sum(dark != 0)), 0.5)
    assert lo <= np.sum(dark == 2) <= hi  # false detections: right or left, equally


def test_indicator_sensing_leaves_the_position_noise_as_it_was() -> None:
    # the indicator draws come from their own generator: the same seed measures the same
    # positions whatever the indicator options
    def measured(**options: float) -> np.ndarray:
        cfg = RoundaboutConfig(obs_mode="measured", **options)  # type: ignore[arg-type]
        p = MeasuredPerception(cfg, _paper_road())
        p.reset(np.random.default_rng(3), _ring_of_cars(30, 0.0))
        return np.array([p.sense(_ring_of_cars(30, 0.5 * j)).scene.xy for j in range(4)])

    base = measured()
    np.testing.assert_array_equal(base, measured(indicator_compliance=0.0))
    np.testing.assert_array_equal(base, measured(indicator_compliance=1.0, indicator_miss=0.9))
    # and the position noise is the perception's rng's draws, one block per decision, as
    # before there were indicators
    rng = np.random.default_rng(3)
    for frame in base:
        noise = rng.standard_normal((30, 3)) * 0.5
        np.testing.assert_allclose(frame - _ring_of_cars(30, 0.0).xy[1:], noise[:, :2])


class _FakeStack:
    """Stands in for PredictionStack: records its construction and every frame."""

    def __init__(self, road: object, dt: float, **kwargs: object) -> None:
        from types import SimpleNamespace

        self.kwargs = kwargs
        self.frames: list[tuple[float, list[str], np.ndarray, np.ndarray | None]] = []
        self.frame: object = None
        self.forecaster = SimpleNamespace(params=SimpleNamespace(dt=0.1, steps=30))

    def reset(self) -> None:
        self.frames.clear()

    def step(
        self,
        time: float,
        ids: list[str],
        z: np.ndarray,
        indicators: np.ndarray | None = None,
        lengths: np.ndarray | None = None,
    ):  # type: ignore[no-untyped-def]
        from types import SimpleNamespace

        self.frames.append((time, list(ids), z, indicators))
        m = len(ids)
        self.frame = SimpleNamespace(ids=tuple(ids), x=np.column_stack([z, np.zeros((m, 2))]),
                                     P=np.tile(np.eye(5), (m, 1, 1)),
                                     merge_probability=np.zeros(m))  # fmt: skip
        return self.frame

    def forecast(self, est: object, traffic: object = None) -> list[list[object]]:
        return [[] for _ in est.ids]  # type: ignore[attr-defined]


def test_predicted_perception_gives_the_stack_the_sensed_indicators(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from roundabout_env.envs import perception

    monkeypatch.setattr(perception, "PredictionStack", _FakeStack)
    cfg = RoundaboutConfig(obs_mode="predicted", indicator_compliance=0.5, indicator_miss=0.0,
                           indicator_false=0.0)  # fmt: skip
    p = perception.PredictedPerception(cfg, _paper_road())
    stack = p.stack
    assert isinstance(stack, _FakeStack)
    assert stack.kwargs["indicator_model"] == cfg.indicator_model  # weighed as sensed
    n = 200
    p.reset(np.random.default_rng(2), _ring_of_cars(n, 0.0))
    for k in range(1, 6):
        p.feed(_ring_of_cars(n, 0.1 * k))
    assert len(stack.frames) == 6
    sent = []
    for _, ids, _z, codes in stack.frames:
        assert codes is not None and codes.dtype == np.int8 and codes.shape == (len(ids),)
        assert ids == [f"c{i}" for i in range(n)]
        sent.append(codes)
    sent_arr = np.array(sent)
    # per driver, the same every frame (no detection errors here); about half signal
    assert np.all(sent_arr == sent_arr[0])
    lo, hi = _binomial_bounds(n, 0.5)
    assert lo <= np.sum(sent_arr[0] == 1) <= hi
    # the scene shows each car's last sensed indicator
    scene = p.sense(_ring_of_cars(n, 0.5)).scene
    assert scene.ids == tuple(f"c{i}" for i in range(n))
    np.testing.assert_array_equal(scene.indicator, sent_arr[-1])


def test_the_real_stack_takes_the_perceptions_indicators() -> None:
    import inspect

    from predictor.stack import PredictionStack
    from roundabout_env.envs.perception import PredictedPerception

    params = inspect.signature(PredictionStack.step).parameters
    if (
        "indicators" not in params
        or "indicator_model" not in inspect.signature(PredictionStack).parameters
    ):
        pytest.skip("PredictionStack does not take indicators yet")
    cfg = RoundaboutConfig(obs_mode="predicted")
    p = PredictedPerception(cfg, _paper_road())
    assert p.stack.indicator_model == cfg.indicator_model
    p.reset(np.random.default_rng(0), _ring_of_cars(8, 0.0))
    for k in range(1, 4):
        p.feed(_ring_of_cars(8, 0.1 * k))  # the stack checks the codes against the ids
    assert p.stack.frame is not None
