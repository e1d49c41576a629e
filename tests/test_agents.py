import dataclasses
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import roundabout_env  # noqa: F401
from agents.cli import main
from agents.evaluate import (
    AgentSpec,
    EpisodeResult,
    EvaluationError,
    agent_spec,
    evaluate,
    make_eval_env,
    paired_difference,
    summarise,
    wilson,
)
from agents.scripted import CautiousAgent, GapAcceptanceAgent, RoutePath
from roundabout_env.scene import EgoState, Scene

# a straight route along +x: approach 0..100 m (yield line at 100), entry point at 110
ROUTE = np.column_stack([np.linspace(0.0, 200.0, 41), np.zeros(41)])


def _ego(s: float, speed: float) -> EgoState:
    return EgoState(
        xy=np.array([s, 0.0]),
        heading=0.0,
        speed=speed,
        lane="a_in_0",
        acceleration=0.0,
        entry_point=np.array([110.0, 0.0]),
        route_xy=ROUTE,
        route_position=s,
        ring_position=100.0,
    )


def _scene(cars: list[tuple[float, float, float, float]]) -> Scene:
    """Cars as (x, y, heading, speed), forecast at constant velocity over 3 s."""
    times = 0.1 * np.arange(1, 31)
    xy = np.array([[x, y] for x, y, _, _ in cars]).reshape(-1, 2)
    h = np.array([c[2] for c in cars])
    v = np.array([c[3] for c in cars])
    hyps = tuple(
        (("cv", 1.0, xy[i] + v[i] * np.outer(times, [math.cos(h[i]), math.sin(h[i])])),)
        for i in range(len(cars))
    )
    return Scene(
        ids=tuple(f"c{i}" for i in range(len(cars))),
        xy=xy,
        heading=h,
        speed=v,
        std=np.zeros((len(cars), 2)),
        merge_probability=np.zeros(len(cars)),
        times=times,
        hypotheses=hyps,
    )


def _follow(
    agent: GapAcceptanceAgent, s: float, cars: list[tuple[float, float, float, float]]
) -> float:
    return agent._follow_speed(RoutePath(ROUTE), _ego(s, 5.0), _scene(cars))


def test_a_car_turning_into_the_path_is_followed_before_its_centre_is_on_it() -> None:
    agent = GapAcceptanceAgent(spaces.Discrete(4))
    # 15 m ahead in the next lane (3.2 m to the left), at 6 m/s: parallel, it is no leader
    assert _follow(agent, 120.0, [(135.0, 3.2, 0.0, 6.0)]) == math.inf
    # turned 0.6 rad toward the path: its point 2 m ahead along its heading is on the
    # path (3.2 - 2 sin 0.6 = 2.07 m < 2.2 m) at x = 135 + 2 cos 0.6 = 136.65; it is
    # followed from there, half a car length (2.5 m) and the 2.5 m gap short of it:
    # Krauss v = -4 + sqrt(16 + 36 + 2 * 4 * 11.65) = 8.05 m/s
    gap = 135.0 + 2.0 * math.cos(0.6) - 120.0 - 2.5 - 2.5
    want = -4.0 + math.sqrt(16.0 + 36.0 + 8.0 * gap)
    assert _follow(agent, 120.0, [(135.0, 3.2, -0.6, 6.0)]) == pytest.approx(want)
    # and a stopped car on the path behind it binds harder: the slowest safe speed wins
    # (gap 140 - 120 - 5 - 2.5 = 12.5 m: v = -4 + sqrt(16 + 100) = 6.77 m/s)
    both = [(135.0, 3.2, -0.6, 6.0), (140.0, 0.0, 0.0, 0.0)]
    assert _follow(agent, 120.0, both) == pytest.approx(-4.0 + math.sqrt(116.0))


def test_a_car_waiting_beside_on_the_ring_is_let_in_then_passed_slowly() -> None:
    agent = GapAcceptanceAgent(spaces.Discrete(4))
    waiting = [(140.0, 3.2, 0.0, 0.0)]  # stopped in the next lane, 20 m ahead
    # on the ring (past the yield line at 100 m) the ego stops behind it as if it led:
    # gap 140 - 120 - 5 - 2.5 = 12.5 m, v = -4 + sqrt(16 + 100)
    let_in = -4.0 + math.sqrt(116.0)
    patience = round(agent.driving.let_in_patience / agent.dt)  # 8 decisions
    for _ in range(patience):
        assert _follow(agent, 120.0, waiting) == pytest.approx(let_in)
    # after 4 s it gives up waiting and passes it at pass_speed
    assert _follow(agent, 120.0, waiting) == agent.driving.pass_speed == 4.0
    # one the ego is already level with is passed slowly at once
    agent.reset()
    assert _follow(agent, 137.0, waiting) == 4.0
    # before its entry joins the ring (at 110 m) a car waiting beside is no one's
    # business (a queue at the next entry would look the same), nor one turning in
    agent.reset()
    assert _follow(agent, 105.0, [(125.0, 3.2, 0.0, 0.0)]) == math.inf
    assert _follow(agent, 105.0, [(120.0, 3.2, -0.6, 6.0)]) == math.inf
    # nor is a car that moves along beside
    assert _follow(agent, 120.0, [(140.0, 3.2, 0.0, 6.0)]) == math.inf


def test_route_projection_gives_arc_length_offset_and_heading() -> None:
    route = RoutePath(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]))
    s, d, h = route.project(np.array([[5.0, 1.0], [11.0, 4.0], [-2.0, 0.0]]))
    np.testing.assert_allclose(s, [5.0, 14.0, 0.0])
    np.testing.assert_allclose(d, [1.0, 1.0, 2.0])
    np.testing.assert_allclose(h, [0.0, math.pi / 2, 0.0])
    with pytest.raises(ValueError, match="polyline"):
        RoutePath(np.zeros((1, 2)))


def test_gap_acceptance_yields_to_a_car_crossing_its_entry_and_goes_when_clear() -> None:
    agent = GapAcceptanceAgent(spaces.Discrete(4))
    ego = _ego(96.0, 3.0)
    route = RoutePath(ROUTE)
    # a car from the side that reaches the entry point (110, 0) in about 2 s
    crossing = _scene([(110.0, -16.0, math.pi / 2, 8.0)])
    assert not agent.may_enter(route, ego, crossing)
    # the same car 100 m away, and one moving away from the entry: no conflict
    assert agent.may_enter(route, ego, _scene([(110.0, -100.0, math.pi / 2, 8.0)]))
    assert agent.may_enter(route, ego, _scene([(110.0, -16.0, -math.pi / 2, 8.0)]))
    # a car ahead on the ego's lane, going its way and far enough, is followed, not feared
    assert agent.may_enter(route, ego, _scene([(130.0, 0.0, 0.0, 9.0)]))
    # yielding near the line means braking; a clear road means speeding up
    agent.reset()
    obs = np.zeros(95, dtype=np.float32)
    near = _ego(97.0, 6.0)
    assert agent.act(obs, {"ego": near, "predictions": crossing}) in (0, 1)
    agent.reset()
    assert agent.act(obs, {"ego": _ego(20.0, 5.0), "predictions": _scene([])}) == 3


def test_car_following_slows_behind_a_stopped_car() -> None:
    agent = GapAcceptanceAgent(spaces.Box(-1.0, 1.0, (1,), np.float32))
    action = agent.act(
        None, {"ego": _ego(40.0, 9.0), "predictions": _scene([(55.0, 0.0, 0.0, 0.0)])}
    )
    assert action.shape == (1,) and action[0] <= -0.5  # hard braking, normalised
    assert agent.action_space.contains(action)


def test_cautious_agent_waits_for_an_empty_sector_after_stopping() -> None:
    agent = CautiousAgent(spaces.Discrete(4))
    route = RoutePath(ROUTE)
    moving = _ego(98.5, 4.0)
    assert not agent.may_enter(route, moving, _scene([]))  # not stopped yet
    stopped = _ego(98.9, 0.0)
    busy = _scene([(110.0, -25.0, math.pi / 2, 8.0)])
    assert not agent.may_enter(route, stopped, busy)
    assert agent.may_enter(route, stopped, _scene([(110.0, -45.0, math.pi / 2, 8.0)]))


def test_scripted_predictive_agent_finishes_ten_truth_episodes_without_a_crash() -> None:
    spec = agent_spec("scripted-predictive", "truth")
    results = evaluate(spec, range(10), workers=1)
    assert [r.outcome for r in results] == ["success"] * 10
    assert all(10.0 < r.time < 60.0 for r in results)


def test_statistics() -> None:
    lo, hi = wilson(0, 200)
    assert lo == 0.0 and 0.01 < hi < 0.02  # 0 of 200: upper bound about 1.9%
    lo, hi = wilson(100, 200)
    assert lo == pytest.approx(0.431, abs=1e-3) and hi == pytest.approx(0.569, abs=1e-3)

    def ep(seed: int, outcome: str, t: float) -> EpisodeResult:
        return EpisodeResult(seed, outcome, t, 5.0, 0, (0, 1))

    a = [ep(0, "success", 20.0), ep(1, "collision", 9.0), ep(2, "success", 30.0)]
    b = [ep(0, "success", 18.0), ep(1, "success", 25.0), ep(2, "success", 26.0)]
    s = summarise(a)
    assert s["success_rate"] == pytest.approx(2 / 3) and s["mean_time_to_exit"] == 25.0
    d = paired_difference(a, b)
    assert d["collision_rate_difference"] == pytest.approx(-1 / 3)
    assert d["success_rate_difference"] == pytest.approx(1 / 3)  # b minus a
    harsh_a = [dataclasses.replace(r, harsh_events=k) for r, k in zip(a, (1, 0, 2), strict=True)]
    harsh_b = [dataclasses.replace(r, harsh_events=k) for r, k in zip(b, (0, 3, 3), strict=True)]
    # (0 - 1 + 3 - 0 + 3 - 2) / 3
    assert paired_difference(harsh_a, harsh_b)["harsh_braking_difference"] == pytest.approx(1.0)
    assert d["both_succeeded"] == 2 and d["time_to_exit_difference"] == pytest.approx(-3.0)
    with pytest.raises(ValueError, match="same seeds"):
        paired_difference(a, b[::-1])


def test_evaluate_cli_writes_json_and_a_plot(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out, pic = tmp_path / "e.json", tmp_path / "e.png"
    rc = main(
        [
            "evaluate",
            "--agent",
            "cautious",
            "--agent",
            "scripted-cv",
            "--seeds",
            "0-2",
            "--workers",
            "1",
            "--json",
            str(out),
            "--plot",
            str(pic),
        ]
    )
    assert rc == 0
    doc = json.loads(out.read_text())
    assert set(doc["agents"]) == {"cautious", "scripted-cv"}
    for d in doc["agents"].values():
        assert d["episodes"] == 3
        for key in (
            "success_rate",
            "collision_rate",
            "timeout_rate",
            "mean_time_to_exit",
            "p95_time_to_exit",
            "mean_min_ttc",
            "harsh_braking_per_episode",
        ):
            assert key in d and len(d[f"{key}_ci95"]) == 2
    assert doc["seeds"] == [0, 1, 2] and "scripted-cv - cautious" in doc["paired"]
    assert pic.stat().st_size > 0
    assert "| cautious |" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--agent", "nope"], "unknown agent 'nope'"),
        (["--agent", "missing/model.zip"], "no such model"),
        (["--agent", "cautious", "--episodes", "3", "--seeds", "0-1"], "--episodes 3"),
        (["--agent", "cautious", "--seeds", "5-2"], "seeds must look like"),
        (["--agent", "cautious", "--env-option", "scenrio=x"], "unknown option(s) ['scenrio']"),
        (["--agent", "cautious", "--env-option", "density"], "--env-option wants key=value"),
        (["--agent", "cautious", "--env-option", "obs_mode=truth"], "with --obs-mode"),
    ],
)
def test_evaluate_cli_errors(args: list[str], message: str, capsys: pytest.CaptureFixture) -> None:
    try:
        rc = main(["evaluate", *args])
    except SystemExit as stop:  # argparse's own errors
        rc = stop.code
    assert rc == 2
    assert message in capsys.readouterr().err


def test_train_checks_the_env_options_against_the_net_before_writing_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    run = tmp_path / "run"
    rc = main(["train", "--obs-mode", "truth", "--timesteps", "64", "--n-envs", "1",
               "--out", str(run), "--no-progress", "--env-option", "ego_start=500"])  # fmt: skip
    assert rc == 2 and not run.exists()
    err = capsys.readouterr().err
    assert "option 'ego_start'" in err and len(err.strip().splitlines()) == 1


def test_evaluate_env_options_reach_the_evaluated_env(monkeypatch: pytest.MonkeyPatch) -> None:
    made: list[dict[str, object]] = []

    def fake_evaluate(spec: AgentSpec, seeds: list[int], workers: int) -> list[object]:
        env = make_eval_env(spec)
        made.append(dict(vars(env.unwrapped.config)))
        env.close()
        return []

    monkeypatch.setattr("agents.evaluate.evaluate", fake_evaluate)
    monkeypatch.setattr("agents.evaluate.report", lambda results, specs: {"agents": {}})
    monkeypatch.setattr("agents.evaluate.table", lambda doc: "")
    rc = main(["evaluate", "--agent", "cautious", "--episodes", "1",
               "--env-option", "density=dense", "--env-option", "ego_start=60"])  # fmt: skip
    assert rc == 0
    assert made[0]["density"] == "dense" and made[0]["ego_start"] == 60


def test_train_resume_and_evaluate_a_model(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run = tmp_path / "run"
    base = [
        "train",
        "--algo",
        "ppo",
        "--obs-mode",
        "truth",
        "--n-envs",
        "1",
        "--out",
        str(run),
        "--eval-every",
        "0",
        "--checkpoint-every",
        "0",
        "--no-progress",
        "--env-option",
        "warmup=10",
        "--env-option",
        "neighbours=4",
    ]
    assert main([*base, "--timesteps", "256"]) == 0
    doc = json.loads((run / "config.json").read_text())
    assert doc["trained_timesteps"] == 256 and doc["obs_mode"] == "truth"
    assert doc["env_options"]["neighbours"] == 4 and doc["wall_seconds"] > 0
    # a second run into the same directory needs --resume; --resume goes on from 256
    assert main([*base, "--timesteps", "512"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*base, "--timesteps", "512", "--resume"]) == 0
    assert json.loads((run / "config.json").read_text())["trained_timesteps"] == 512

    from stable_baselines3 import PPO

    model = PPO.load(run / "model.zip")
    env = gym.make("Roundabout-v0", warmup=10.0, neighbours=4)
    from agents.train import wrap_for_training

    env = wrap_for_training(env)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))
    env.close()
    results = evaluate(agent_spec(str(run)), [0], workers=1)
    assert results[0].outcome in ("success", "collision", "timeout")
    # a model runs on its own env id unless another is named
    assert agent_spec(str(run)).env_id == "Roundabout-v0"
    assert agent_spec(str(run), env_id="RoundaboutThreeArm-v0").env_id == "RoundaboutThreeArm-v0"
    # naming a roundabout drops the model's own (and its id's fixed scenario)
    spec = agent_spec(str(run), env_id="RoundaboutRandom-v0",
                      env_options=[("net_file", "my.net.xml")])  # fmt: skip
    assert dict(spec.options)["scenario"] is None and dict(spec.options)["net_file"] == "my.net.xml"
    # evaluation options join the model's own, replacing those of the same name
    spec = agent_spec(str(run), env_options=[("density", "dense"), ("warmup", 20)])
    assert dict(spec.options) == {
        "warmup": 20,
        "neighbours": 4,
        "density": "dense",
        "action_type": "discrete",
        "decision_features": True,
    }
    # a run from before the decision features (no such key) is given the layout of before
    doc = json.loads((run / "config.json").read_text())
    old = tmp_path / "old-run"
    old.mkdir()
    doc["env_options"].pop("decision_features")
    (old / "config.json").write_text(json.dumps(doc))
    assert dict(agent_spec(str(old)).options)["decision_features"] is False
    # the model on the wrong observation mode, or on an env with another observation space
    with pytest.raises(EvaluationError, match="trained on obs_mode 'truth'"):
        agent_spec(str(run), "predicted")
    doc = json.loads((run / "config.json").read_text())
    doc["env_options"].pop("neighbours")
    (run / "config.json").write_text(json.dumps(doc))
    with pytest.raises(EvaluationError, match="trained for observations"):
        evaluate(agent_spec(str(run)), [0], workers=1)


def test_episode_frames_as_gif_png_folder_or_mp4_fallback(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import shutil

    from PIL import Image

    from agents.episode import write_frames

    frames = [np.full((20, 30, 3), 40 * i, dtype=np.uint8) for i in range(4)]
    gif = write_frames(frames, tmp_path / "a.gif", fps=2)
    with Image.open(gif) as im:
        assert im.n_frames == 4 and im.size == (30, 20)
    folder = write_frames(frames, tmp_path / "frames", fps=2)
    assert sorted(p.name for p in folder.iterdir())[-1] == "frame_0003.png"
    monkeypatch.setattr(shutil, "which", lambda _: None)  # no ffmpeg: PNG frames instead
    out = write_frames(frames, tmp_path / "b.mp4", fps=2)
    assert out == tmp_path / "b" and len(list(out.glob("*.png"))) == 4


@pytest.mark.parametrize(("algo", "space"), [("sac", spaces.Box), ("dqn", spaces.Discrete)])
def test_sac_and_dqn_train_on_their_action_types(algo: str, space: type, tmp_path: Path) -> None:
    run = tmp_path / algo
    args = ["train", "--algo", algo, "--obs-mode", "measured", "--timesteps", "200",
            "--n-envs", "1", "--out", str(run), "--eval-every", "0", "--checkpoint-every", "0",
            "--no-progress", "--env-option", "warmup=10"]  # fmt: skip
    assert main(args) == 0
    doc = json.loads((run / "config.json").read_text())
    expected = "continuous" if algo == "sac" else "discrete"
    assert doc["env_options"]["action_type"] == expected
    spec = agent_spec(str(run))
    from agents.evaluate import make_eval_env
    from agents.train import load_model

    env = make_eval_env(spec)
    try:
        assert isinstance(env.action_space, space)
        model = load_model(run, env)
        obs, _ = env.reset(seed=1)
        action, _ = model.predict(obs, deterministic=True)
        env.step(action)
    finally:
        env.close()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--env-option", "nope=1"], "unknown option(s) ['nope']"),
        (["--env-option", "bad"], "wants key=value"),
        (["--env", "NoSuch-v0"], "unknown environment id 'NoSuch-v0'"),
        (["--algo", "sac", "--env-option", "action_type=discrete"], "sac needs action_type"),
        (["--env-option", "obs_mode=truth"], "with --obs-mode"),
    ],
)
def test_train_cli_errors_leave_no_run_behind(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    run = tmp_path / "run"
    assert main(["train", "--out", str(run), "--timesteps", "10", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not run.exists()


def test_evaluate_unknown_env_id() -> None:
    with pytest.raises(EvaluationError, match="unknown environment id"):
        agent_spec("cautious", env_id="NoSuch-v0")


def test_an_mp4_episode_without_ffmpeg_is_refused_before_driving(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import shutil

    from agents import episode
    from agents.episode import EpisodeError, check_episode_path, record_episode

    def no_env(*args: object, **kwargs: object) -> None:
        raise AssertionError("the episode was driven before the path was checked")

    monkeypatch.setattr(shutil, "which", lambda _: None)
    monkeypatch.setattr(episode.gym, "make", no_env)
    with pytest.raises(EpisodeError, match=r"ffmpeg.*\.gif.*directory"):
        record_episode(tmp_path / "e.mp4")
    with pytest.raises(EpisodeError, match=r"unknown episode format '\.png'"):
        check_episode_path(tmp_path / "e.png")
    with pytest.raises(ValueError, match="does not exist"):
        check_episode_path(tmp_path / "no" / "e.gif")
    (tmp_path / "frames").mkdir()
    check_episode_path(tmp_path / "frames")  # an existing folder of PNG frames is fine
    check_episode_path(tmp_path / "e.gif")
    assert list(tmp_path.iterdir()) == [tmp_path / "frames"]


def test_train_into_a_path_under_a_file_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    (tmp_path / "file").write_text("x")
    assert main(["train", "--out", str(tmp_path / "file" / "run"), "--timesteps", "10"]) == 2
    err = capsys.readouterr().err
    assert "cannot create the run directory" in err and len(err.strip().splitlines()) == 1
