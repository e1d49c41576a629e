import dataclasses
import itertools
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import roundabout_env
from roundabout_env.config import ConfigError
from tests.checks import assert_checkers_pass

MODES = ("truth", "measured", "predicted")


@pytest.mark.parametrize("env_id", list(roundabout_env.ENV_IDS))
@pytest.mark.parametrize("obs_mode", MODES)
@pytest.mark.parametrize("action_type", ("discrete", "continuous"))
def test_gymnasium_and_sb3_checkers_pass_without_warnings(
    env_id: str, obs_mode: str, action_type: str
) -> None:
    env = gym.make(env_id, obs_mode=obs_mode, action_type=action_type, warmup=20.0)
    try:
        assert_checkers_pass(env)
    finally:
        env.close()


def test_dict_observations_pass_the_checker() -> None:
    env = gym.make("Roundabout-v0", obs_format="dict", obs_mode="predicted", warmup=20.0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped, skip_render_check=True)
        obs, _ = env.reset(seed=3)
        assert set(obs) == {"ego", "neighbours"} and obs["neighbours"].shape == (6, 17)
    finally:
        env.close()


def _rollout(seed: int, steps: int = 200) -> list[tuple[np.ndarray, float, dict]]:
    env = gym.make("Roundabout-v0", warmup=20.0)
    out = []
    try:
        obs, info = env.reset(seed=seed)
        actions = np.random.default_rng(0)
        for _ in range(steps):
            obs, r, term, trunc, info = env.step(int(actions.integers(4)))
            out.append((obs.copy(), r, {k: v for k, v in info.items() if k != "rewards"}))
            if term or trunc:
                obs, info = env.reset()
    finally:
        env.close()
    return out


def _assert_same(a: object, b: object) -> None:
    """Equal, recursing into dicts and tuples, arrays bit for bit."""
    if dataclasses.is_dataclass(a):
        assert type(a) is type(b)
        _assert_same(vars(a), vars(b))
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys()
        for k in a:
            _assert_same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert isinstance(b, type(a)) and len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same(x, y)
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
    else:
        assert a == b


def test_same_seed_same_episode_other_seed_differs() -> None:
    a, b, c = _rollout(5), _rollout(5), _rollout(6, steps=20)
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb
        _assert_same(ia, ib)
    assert any(not np.array_equal(x[0], y[0]) for x, y in zip(a[:20], c, strict=True))


def test_a_collision_costs_the_collision_penalty_and_ends_the_episode() -> None:
    """Rewards are named terms summing to the reward; full throttle ends in a collision."""
    env = gym.make("Roundabout-v0", warmup=30.0, ego_route=(2, 0))
    try:
        env.reset(seed=1)
        for _ in range(120):
            _, r, term, trunc, info = env.step(3)  # full throttle, never yields
            assert set(info["rewards"]) == {
                "progress",
                "success",
                "collision",
                "time",
                "harsh_braking",
            }
            assert r == pytest.approx(sum(info["rewards"].values()))
            if term or trunc:
                break
    finally:
        env.close()
    assert info["collision"] and term and not info["is_success"]
    assert info["rewards"]["collision"] == -5.0  # the documented default weight
    assert r < -4.9  # the other terms of one step are a few hundredths


def test_bad_actions_and_call_order_are_clear_errors() -> None:
    env = gym.make("Roundabout-v0", warmup=10.0)
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(0)
    env.reset(seed=0)
    for bad in (4, -1, 1.5, "brake", True):
        with pytest.raises(ValueError, match=r"action must be an int in 0\.\.3"):
            env.unwrapped.step(bad)
    env.close()
    with pytest.raises(RuntimeError, match="close"):
        env.unwrapped.step(0)
    cont = gym.make("Roundabout-v0", action_type="continuous", warmup=10.0)
    cont.reset(seed=0)
    for bad in (np.array([2.0]), np.array([np.nan]), np.zeros(2)):
        with pytest.raises(ValueError, match="action"):
            cont.unwrapped.step(bad)
    cont.close()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"obs_mod": "truth"}, "unknown option"),
        ({"obs_mode": "magic"}, "obs_mode"),
        ({"neighbours": 0}, "neighbours"),
        ({"neighbour_intent": "yes"}, "option 'neighbour_intent' must be true or false"),
        ({"decision_features": 1}, "option 'decision_features' must be true or false"),
        ({"decision_period": 0.25}, "multiple of 'step_length'"),
        ({"scenario": "nowhere"}, "scenario"),
        ({"reward": {"speed": 1.0}}, "unknown reward weight"),
        ({"sensor_range": "far"}, "sensor_range"),
        ({"ego_route": (0, 0)}, r"option 'ego_route': \(0, 0\) is not a route of 'paper'"),
        ({"ego_route": (1, 7)}, r"option 'ego_route': \(1, 7\)"),
    ],
)
def test_bad_options_name_the_key(options: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        gym.make("Roundabout-v0", **options)


def test_render_gives_an_rgb_array() -> None:
    env = gym.make("Roundabout-v0", render_mode="rgb_array", warmup=10.0)
    try:
        env.reset(seed=2)
        frame = env.render()
        assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
        assert frame.std() > 0
    finally:
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize("obs_mode", ["truth", "predicted"])
def test_soak_1000_resets_leak_no_process_file_or_memory(obs_mode: str) -> None:
    import os
    import resource

    def open_files() -> int:
        return len(os.listdir(f"/proc/{os.getpid()}/fd"))

    env = gym.make("Roundabout-v0", warmup=2.0, obs_mode=obs_mode)
    env.reset(seed=0)
    files0 = open_files()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for i in range(1000):
        env.reset(seed=i)
        env.step(2)
    env.close()
    assert open_files() <= files0 + 2
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert rss <= 1.10 * rss0  # peak resident memory grew by at most 10%


def _make_env() -> gym.Env:  # type: ignore[type-arg]
    import roundabout_env  # noqa: F401  (registers the ids in the subprocess)

    return gym.make("Roundabout-v0", warmup=10.0)


def test_vectorised_one_sumo_per_process() -> None:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    envs = gym.make_vec("Roundabout-v0", num_envs=2, vectorization_mode="async", warmup=10.0)
    try:
        obs, _ = envs.reset(seed=[1, 2])
        assert obs.shape == (2, 8 + 6 * 17) and not np.array_equal(obs[0], obs[1])
        obs, reward, *_ = envs.step(np.array([2, 3]))
        assert reward.shape == (2,)
    finally:
        envs.close()
    envs = gym.make_vec("Roundabout-v0", num_envs=2, vectorization_mode="async", warmup=10.0)
    try:  # info objects of different sizes pass through, one per environment
        _, info = envs.reset(seed=[1, 2])
        assert info["predictions"].shape == (2,) and info["ego"][1].route_xy.shape[1] == 2
        _, *_, info = envs.step(np.array([2, 2]))
        assert all(math.isfinite(t) or t == math.inf for t in info["ttc"])
    finally:
        envs.close()
    vec = SubprocVecEnv([_make_env, _make_env])
    try:
        vec.seed(3)
        obs = vec.reset()
        obs, reward, done, _ = vec.step(np.array([2, 2]))
        assert done.shape == (2,)
        assert obs.shape == (2, 8 + 6 * 17) and reward.shape == (2,)
    finally:
        vec.close()


def test_predicted_render_draws_the_stack() -> None:
    env = gym.make("Roundabout-v0", obs_mode="predicted", render_mode="rgb_array", warmup=30.0)
    try:
        env.reset(seed=4)
        steps = 0
        obs, *_ = env.step(2)
        while obs[8] == 0 and steps < 60:  # until a tracked car is in range (row 0, present)
            obs, *_ = env.step(2)
            steps += 1
        assert obs[8] == 1
        frame = env.render()
        plain = gym.make("Roundabout-v0", render_mode="rgb_array", warmup=30.0)
        plain.reset(seed=4)
        for _ in range(steps + 1):
            plain.step(2)
        other = plain.render()
        plain.close()
        assert frame.shape == other.shape
        assert not np.array_equal(frame, other)  # ellipses and forecasts drawn on top
    finally:
        env.close()


@pytest.mark.parametrize("obs_mode", MODES)
def test_cars_already_on_the_road_at_reset_are_observed(obs_mode: str) -> None:
    env = gym.make("Roundabout-v0", obs_mode=obs_mode, warmup=60.0, sensor_range=200.0)
    try:
        obs, _ = env.reset(seed=4)
        for _ in range(2):
            obs, *_ = env.step(2)
        present = obs[8::17][:6]  # each row's "present" column
        assert present.sum() >= 3  # medium traffic after a minute: cars all around
        assert len(env.unwrapped._states.ids) > 5
    finally:
        env.close()


@pytest.mark.parametrize("obs_mode", MODES)
def test_info_carries_what_the_observation_is_built_from(obs_mode: str) -> None:
    env = gym.make("Roundabout-v0", obs_mode=obs_mode, warmup=60.0, sensor_range=200.0)
    try:
        obs, info = env.reset(seed=7)
        for _ in range(40):
            obs, *_, info = env.step(2)
            if len(info["predictions"].ids) >= 2:
                break
        pred, ego = info["predictions"], info["ego"]
        n = len(pred.ids)
        assert n >= 2 and obs[8] == 1
        assert pred.xy.shape == (n, 2) and pred.std.shape == (n, 2)
        assert len(pred.hypotheses) == n and pred.times[-1] == pytest.approx(3.0)
        for hyps in pred.hypotheses:
            assert sum(p for _, p, _ in hyps) == pytest.approx(1.0)
            assert all(mean.shape == (len(pred.times), 2) for *_, mean in hyps)
        # the observation's nearest row is the nearest car of info, in the ego's frame
        d = np.hypot(*(pred.xy - ego.xy).T)
        near = int(np.argmin(d))
        row = obs[8:25]  # after the 8 ego features, the first row of 17
        assert np.hypot(row[1], row[2]) == pytest.approx(d[near], abs=1e-3)
        assert row[5] == pytest.approx(pred.speed[near], abs=1e-4)
        assert row[8] == pytest.approx(pred.merge_probability[near], abs=1e-6)
        # the ego's entry joins the ring at the ring radius from the centre
        r = np.hypot(*(ego.entry_point - env.unwrapped.road.centre))
        assert r == pytest.approx(env.unwrapped.road.ring_radius, abs=1.0)
        if obs_mode != "predicted":  # one constant-velocity hypothesis per car
            (_, _, mean), *rest = pred.hypotheses[near]
            v = pred.speed[near] * np.array(
                [np.cos(pred.heading[near]), np.sin(pred.heading[near])]
            )
            assert not rest
            np.testing.assert_allclose(mean[-1], pred.xy[near] + 3.0 * v, atol=1e-9)
    finally:
        env.close()


def test_human_render_draws_into_a_window_without_returning_frames() -> None:
    import matplotlib

    matplotlib.use("Agg")  # no display on CI: the window is a figure that is never shown
    import matplotlib.pyplot as plt

    # without a display, or on Agg, it says so once and draws all the same (at make when
    # there is no display, at the first frame on Agg: tests/test_frames.py)
    with pytest.warns(UserWarning, match="cannot show frames here"):
        env = gym.make("Roundabout-v0", render_mode="human", warmup=10.0)
        env.reset(seed=2)  # reset and step draw by themselves in human mode
    try:
        window = env.unwrapped._window
        assert window is not None and plt.fignum_exists(window.number)
        env.step(2)
        assert env.render() is None
        assert window.axes and window.axes[0].lines  # cars drawn
    finally:
        env.close()
    assert not plt.fignum_exists(window.number)


def _ttc(xy: list, heading: list, speed: list) -> float:
    from roundabout_env.envs.ttc import time_to_collision

    xy_, h, v = np.array(xy, dtype=float), np.array(heading, dtype=float), np.array(speed, float)
    return time_to_collision(xy_[0], h[0], v[0], xy_[1:], h[1:], v[1:])


@pytest.mark.parametrize(
    ("xy", "heading", "speed", "expected"),
    [
        ([[0, 0], [20, 0]], [0, 0], [10, 5], 3.0),  # 15 m bumper gap closing at 5 m/s
        ([[0, 0], [20, 3.2]], [0, math.pi], [10, 10], math.inf),  # passes in the other lane
        ([[0, 0], [3, 0]], [0, 0], [0, 0], 0.0),  # boxes overlap now
        ([[0, 0], [7.5, 0]], [0, 0], [0, 0], math.inf),  # standing queue
        ([[0, 0], [20, 0]], [0, 0], [10, 10], math.inf),  # same speed: never closer
        ([[0, 0], [80, 0]], [0, 0], [10, 0], math.inf),  # 7.5 s away: beyond the 5 s horizon
    ],
)
def test_time_to_collision_of_boxes(xy: list, heading: list, speed: list, expected: float) -> None:
    assert _ttc(xy, heading, speed) == pytest.approx(expected)


def test_time_to_collision_of_a_crossing_car_is_when_the_boxes_first_touch() -> None:
    # both reach (20, 0) at 2 s; at right angles the bounding box of the other car in the
    # ego's frame is 3.4 m each side on both axes (2.5 + 0.9), reached 0.34 s earlier
    ttc = _ttc([[0, 0], [20, -20]], [0, math.pi / 2], [10, 10])
    assert ttc == pytest.approx(1.66)


def test_predicted_neighbour_rows_follow_the_sumo_truth() -> None:
    """The stack's estimates in the observation are within a few decimetres of SUMO's truth.

    Bound: mean position error under 0.5 m and 95% of rows under 1.2 m (the map-aided
    tracker averages 0.25 m on the paper's noise; new tracks and hard braking give the
    tail). The observation rows are checked against the scene they are built from.
    """
    env = gym.make("Roundabout-v0", obs_mode="predicted", warmup=60.0, sensor_range=80.0)
    errors = []
    try:
        obs, info = env.reset(seed=11)
        for _ in range(80):
            obs, _, term, trunc, info = env.step(2 if info["ego_speed"] < 8.0 else 1)
            if term or trunc:
                obs, info = env.reset(seed=12)
            scene, truth = info["predictions"], env.unwrapped._states
            ego = truth.index("ego")
            eh = truth.heading[ego]
            for i, car in enumerate(scene.ids):
                if car in truth.ids:
                    j = truth.index(car)
                    errors.append(float(np.hypot(*(scene.xy[i] - truth.xy[j]))))
            rows = obs[8:].reshape(-1, 17)
            rows = rows[rows[:, 0] == 1]
            # each present row is one car of the scene, in the ego frame
            rel = scene.xy - truth.xy[ego]
            ahead = np.cos(eh) * rel[:, 0] + np.sin(eh) * rel[:, 1]
            for row in rows:
                assert np.min(np.abs(ahead - row[1])) < 1e-3
    finally:
        env.close()
    errors_ = np.array(errors)
    assert len(errors_) > 200
    assert errors_.mean() < 0.5, errors_.mean()
    assert np.quantile(errors_, 0.95) < 1.2, np.quantile(errors_, 0.95)


def test_predicted_mode_measures_with_the_configured_noise_and_forecasts_with_context() -> None:
    """What the stack is fed and what the scene carries, against independent references.

    Fed: every car in range but the ego, with noise of the configured std (residuals
    against SUMO's truth, within 15%). Carried: the forecaster's hypotheses for the
    stack's frame with each car's context (entry arm, exits passed, merge posterior).
    """
    from predictor.tracks import wrap_angle

    env = gym.make("Roundabout-v0", obs_mode="predicted", warmup=60.0, sensor_range=80.0)
    inner = env.unwrapped
    residuals, fed = [], []
    try:
        inner.reset(seed=21)
        stack = inner._stack
        original = stack.step
        fed_states = []  # the SUMO states perception is sensing now (it senses each in turn)
        feed = inner._perception.feed

        def feed_spy(states):  # type: ignore[no-untyped-def]
            fed_states.append(states)
            return feed(states)

        inner._perception.feed = feed_spy

        def spy(time, ids, z, indicators=None, lengths=None):  # type: ignore[no-untyped-def]
            truth = fed_states[-1]
            assert truth.time == pytest.approx(time)
            for car, zi in zip(ids, z, strict=True):
                j = truth.index(car)
                residuals.append([*(zi[:2] - truth.xy[j]), wrap_angle(zi[2] - truth.heading[j])])
            fed.extend(ids)
            assert lengths is not None and len(lengths) == len(ids)  # SUMO's, as seen
            for car, length in zip(ids, lengths, strict=True):
                assert length == truth.length[truth.index(car)]
            return original(time, ids, z, indicators=indicators, lengths=lengths)

        stack.step = spy
        for _ in range(40):
            _, _, term, trunc, info = inner.step(2)
            frame = stack.frame
            scene = info["predictions"]
            assert "ego" not in scene.ids and "ego" not in stack.track_ids
            if frame.ids:
                # every car of the frame and the ego on its route are the scene
                ego = inner._perception.ego_traffic(fed_states[-1])
                assert ego is not None and ego[1][0].exit_arm == info["route"][1]
                want = stack.forecast(frame, traffic=ego)
                got = [[(n, p) for n, p, _ in h] for h in scene.hypotheses]
                assert got == [[(h.name, h.probability) for h in car] for car in want]
            if term or trunc:
                break
    finally:
        env.close()
    r = np.array(residuals)
    assert len(r) > 300 and "ego" not in fed
    cfg = inner.config
    np.testing.assert_allclose(r[:, :2].std(axis=0), cfg.xy_std, rtol=0.15)
    assert abs(r[:, 2].std() / cfg.heading_std - 1) < 0.15


def test_ego_exits_to_pass_counts_down_over_a_whole_episode() -> None:
    """Observation index 4: 2 exits to pass from arm 0 to arm 3, then 1, then 0 before leaving."""
    from agents.scripted import AGENTS

    env = gym.make("Roundabout-v0", obs_mode="truth", ego_route=(0, 3), warmup=20.0)
    agent = AGENTS["cautious"].for_env(env)
    seen = []
    try:
        obs, info = env.reset(seed=5)
        agent.reset()
        seen.append(float(obs[4]))
        for _ in range(120):
            obs, _, term, trunc, info = env.step(agent.act(obs, info))
            seen.append(float(obs[4]))
            if term or trunc:
                break
        assert info["is_success"]
    finally:
        env.close()
    assert seen[0] == 2.0 and seen[-1] == 0.0
    assert set(seen) == {0.0, 1.0, 2.0}
    assert all(b <= a for a, b in itertools.pairwise(seen))


@pytest.mark.parametrize("obs_mode", ["truth", "predicted"])
def test_neighbour_intent_is_one_more_column_from_the_route_hypotheses(obs_mode: str) -> None:
    """With ``neighbour_intent`` each row gains 1 - reach_probability of the ego's merge."""
    from predictor.forecast import Forecaster

    env = gym.make("Roundabout-v0", obs_mode=obs_mode, neighbour_intent=True, warmup=30.0,
                   ego_route=(2, 0))  # fmt: skip
    plain = gym.make("Roundabout-v0", obs_mode=obs_mode, warmup=30.0, ego_route=(2, 0))
    try:
        assert env.observation_space.shape == (8 + 6 * 18,)
        assert plain.observation_space.shape == (8 + 6 * 17,)
        obs, info = env.reset(seed=3)
        inner = env.unwrapped
        fc = Forecaster(inner.road)
        between = 0
        for _ in range(30):
            scene = info["predictions"]
            leave = scene.leave_probability
            assert leave.shape == (len(scene.ids),) and np.all((leave >= 0) & (leave <= 1))
            ego = info["ego"]
            state = np.array([*ego.xy, ego.heading, ego.speed, 0.0])
            from predictor.forecast import CarContext

            lane = fc.merge_lane(state, CarContext(entry_arm=2, exit_arm=0))
            if lane is not None and obs_mode == "truth" and len(scene.ids):
                x = np.column_stack([scene.xy, scene.heading, scene.speed, np.zeros(len(leave))])
                np.testing.assert_allclose(leave, 1 - fc.reach_probability(x, lane), atol=1e-12)
            if lane is None:
                np.testing.assert_array_equal(leave, 1.0)
            between += int(np.any((leave > 0.01) & (leave < 0.99)))
            rows = obs[8:].reshape(6, 18)
            present = rows[:, 0] == 1
            assert np.all((rows[present, 15] >= 0) & (rows[present, 15] <= 1))
            obs, _, term, trunc, info = env.step(2)
            if term or trunc:
                break
        assert between > 0  # some car was neither surely leaving nor surely coming
    finally:
        env.close()
        plain.close()


@pytest.mark.parametrize("obs_mode", ["truth", "predicted"])
def test_decision_features_follow_the_scene_and_the_route(obs_mode: str) -> None:
    """The env's gap-acceptance columns are those of its own scene and the ego's route.

    Recomputed here from ``info`` alone: the yield line and the entry point's arc length
    along ``route_xy`` (the entry point projected by hand), the scene's hypotheses.
    """
    from roundabout_env.envs.decision import decision_features, go_time

    env = gym.make("Roundabout-v0", obs_mode=obs_mode, warmup=30.0, ego_route=(2, 0))
    old = gym.make("Roundabout-v0", obs_mode=obs_mode, warmup=30.0, decision_features=False)
    try:
        assert env.observation_space.shape == (8 + 6 * 17,)
        assert old.observation_space.shape == (5 + 6 * 15,)
        obs, info = env.reset(seed=5)
        firsts = 0
        for _ in range(40):
            ego, scene = info["ego"], info["predictions"]
            pts = ego.route_xy
            arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
            fine = np.linspace(0.0, arc[-1], 20001)
            line = np.column_stack(
                [np.interp(fine, arc, pts[:, 0]), np.interp(fine, arc, pts[:, 1])]
            )
            s_entry = fine[np.argmin(np.hypot(*(line - ego.entry_point).T))]
            to_entry = s_entry - ego.route_position
            to_yield = ego.ring_position - ego.route_position
            want_ego, want_rows = decision_features(
                scene, ego.entry_point, to_yield, to_entry, ego.speed
            )
            np.testing.assert_allclose(obs[5:8], want_ego, atol=0.02)
            assert obs[5] == pytest.approx(go_time(float(obs[1]), float(obs[0])), abs=1e-4)
            rows = obs[8:].reshape(6, 17)
            c, s = math.cos(ego.heading), math.sin(ego.heading)
            for row in rows[rows[:, 0] == 1]:
                # the scene's car at this row's ego-frame position
                world = ego.xy + row[1] * np.array([c, s]) + row[2] * np.array([-s, c])
                j = int(np.argmin(np.hypot(*(scene.xy - world).T)))
                np.testing.assert_allclose(row[15:], want_rows[j], atol=0.02)
                firsts += int(row[16] > 0.5)
            obs, _, term, trunc, info = env.step(2 if ego.speed < 6.0 else 1)
            if term or trunc:
                break
        assert firsts > 0  # some car did come first in the episode
    finally:
        env.close()
        old.close()
