"""DAgger before reinforcement learning (agents/imitation.py), on a toy env and on the real one."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from agents.imitation import ImitationConfig, collect, fit
from agents.train import TrainConfig, TrainingError


class Corridor(gym.Env[Any, Any]):
    """x in [0, 1]; the right action is 3 above 0.5 and 0 below. Ends after ``length`` steps.

    Reward 1 per step on which the action was the right one; ``info["x"]`` is the state.
    """

    def __init__(self, length: int = 5) -> None:
        self.observation_space = spaces.Box(0.0, 1.0, (2,), np.float32)
        self.action_space = spaces.Discrete(4)
        self.length = length

    def _obs(self) -> np.ndarray:
        return np.array([self.x, 1.0 - self.x], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
        super().reset(seed=seed)
        self.t = 0
        self.x = float(self.np_random.random())
        return self._obs(), {"x": self.x}

    def step(self, action: Any) -> Any:
        right = 3 if self.x > 0.5 else 0
        reward = 1.0 if int(action) == right else 0.0
        self.t += 1
        self.x = float(self.np_random.random())
        done = self.t >= self.length
        return self._obs(), reward, done, False, {"x": self.x, "is_success": done}


class Teacher:
    """Knows the rule, from the info (not the observation), as the scripted agents do."""

    def __init__(self) -> None:
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def act(self, obs: Any, info: dict[str, Any]) -> int:
        return 3 if info["x"] > 0.5 else 0


def _model(n_envs: int = 2) -> tuple[Any, Any]:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    envs = DummyVecEnv([Corridor] * n_envs)
    envs.seed(0)
    model = PPO("MlpPolicy", envs, n_steps=16, batch_size=16, seed=0, verbose=0,
                policy_kwargs={"net_arch": [16, 16]})  # fmt: skip
    return model, envs


def test_collect_labels_every_step_with_the_teacher_and_discounts_the_returns() -> None:
    model, envs = _model()
    teachers = [Teacher(), Teacher()]
    got = collect(model, envs, teachers, episodes=4, beta=1.0, rng=np.random.default_rng(0),
                  gamma=0.5)  # fmt: skip
    obs = np.stack(got["obs"])
    # each label is the rule applied to the observation it was stored with
    np.testing.assert_array_equal(got["actions"], np.where(obs[:, 0] > 0.5, 3, 0))
    # the teacher drove (beta 1): every step earned 1; episodes of 5 steps, gamma 0.5:
    # returns 1 + 0.5 + ... back from the end: 1.9375, 1.875, 1.75, 1.5, 1
    assert got["steps"] == 2 * 10 and len(got["actions"]) == 20
    per_env = got["returns"].reshape(-1, 2).T  # steps alternate between the two envs
    np.testing.assert_allclose(per_env[0], [1.9375, 1.875, 1.75, 1.5, 1.0] * 2)
    assert got["outcomes"] == {"success": 4, "collision": 0, "timeout": 0}
    # a teacher is reset at the start and after each of its env's episodes
    assert [t.resets for t in teachers] == [3, 3]


def test_collect_lets_the_student_drive_when_beta_is_zero() -> None:
    model, envs = _model()
    got = collect(model, envs, [Teacher(), Teacher()], episodes=2, beta=0.0,
                  rng=np.random.default_rng(0), gamma=0.9)  # fmt: skip
    obs = np.stack(got["obs"])
    student, _ = model.predict(obs, deterministic=True)
    right = np.where(obs[:, 0] > 0.5, 3, 0)
    # labels stay the teacher's, while the returns are those of the student's driving
    np.testing.assert_array_equal(got["actions"], right)
    hits = (student == right).astype(float).reshape(-1, 2).T
    g = np.zeros_like(hits)
    run = np.zeros(2)
    for k in range(hits.shape[1] - 1, -1, -1):
        run = hits[:, k] + 0.9 * run
        g[:, k] = run
    np.testing.assert_allclose(got["returns"].reshape(-1, 2).T, g, atol=1e-12)


def test_fit_copies_the_teacher_and_fits_the_value_to_the_returns() -> None:
    model, _ = _model()
    rng = np.random.default_rng(1)
    x = rng.random(600)
    obs = [np.array([v, 1.0 - v], dtype=np.float32) for v in x]
    actions = np.where(x > 0.5, 3, 0)
    returns = np.where(x > 0.5, 2.0, -1.0)
    cfg = ImitationConfig(updates=600, learning_rate=3e-3)
    before, _ = model.predict(np.stack(obs), deterministic=True)
    assert np.mean(before == actions) < 0.9
    out = fit(model, obs, actions, returns, cfg, rng)
    assert out["accuracy"] > 0.97
    after, _ = model.predict(np.stack(obs), deterministic=True)
    assert np.mean(after == actions) == pytest.approx(out["accuracy"])
    import torch

    with torch.no_grad():
        values = model.policy.predict_values(torch.as_tensor(np.stack(obs))).numpy().ravel()
    assert np.mean(np.abs(values - returns)) < 0.3


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"teacher": "nobody"}, "unknown teacher"),
        ({"rounds": 0}, "rounds must be a positive integer"),
        ({"beta": 1.5}, "beta must be within"),
        ({"learning_rate": 0.0}, "learning_rate must be positive"),
        ({"first_round": -1}, "first_round must be >= 0"),
    ],
)
def test_bad_imitation_settings_are_refused(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(TrainingError, match=message):
        ImitationConfig(**kwargs)


def test_imitation_needs_discrete_actions_and_known_hyperparameters() -> None:
    with pytest.raises(TrainingError, match="imitation needs discrete actions"):
        TrainConfig(algo="sac", imitation=ImitationConfig())
    with pytest.raises(TrainingError, match="timesteps must be an integer >= 1"):
        TrainConfig(algo="ppo", timesteps=0)
    with pytest.raises(TrainingError, match=r"unknown ppo hyperparameter\(s\) \['learnin_rate'\]"):
        TrainConfig(algo="ppo", hyperparameters=(("learnin_rate", 1e-4),))
    cfg = TrainConfig(algo="ppo", hyperparameters=(("learning_rate", 1e-5),))
    assert cfg.settings["learning_rate"] == 1e-5 and cfg.settings["n_steps"] == 256


def test_train_cli_imitation_only_then_evaluate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from agents.cli import main

    out = tmp_path / "dagger"
    rc = main(["train", "--imitate", "scripted-predictive", "--imitation-rounds", "2",
               "--imitation-episodes", "1", "--timesteps", "0", "--obs-mode", "truth",
               "--n-envs", "1", "--eval-every", "0", "--checkpoint-every", "0",
               "--hyperparameter", "learning_rate=3e-5", "--out", str(out),
               "--env-option", "warmup=20"])  # fmt: skip
    assert rc == 0
    printed = capsys.readouterr().out
    assert "imitation round 0" in printed and "imitation round 1" in printed
    doc = json.loads((out / "config.json").read_text())
    rounds = doc["imitation"]["rounds_record"]
    assert [r["round"] for r in rounds] == [0, 1] and rounds[0]["beta"] == 1.0
    # the teacher drove round 0's one episode; labels accumulate over the rounds
    assert sum(rounds[0][k] for k in ("success", "collision", "timeout")) == 1
    assert 0 < rounds[0]["labels"] < rounds[1]["labels"] == doc["imitation"]["steps"]
    assert doc["trained_timesteps"] == 0 and doc["hyperparameters"]["learning_rate"] == 3e-5
    assert doc["env_options"]["decision_features"] is True
    # the labels on disk are those of the record, returns NaN only after the last finish
    saved = np.load(out / "imitation.npz")
    assert saved["actions"].size == doc["imitation"]["steps"] == saved["obs"].shape[0]
    finished = ~np.isnan(saved["returns"])
    assert finished.any() and np.all(saved["returns"][finished] != 0.0)
    rc = main(["evaluate", "--agent", str(out), "--episodes", "1", "--workers", "1"])
    assert rc == 0 and str(out) in capsys.readouterr().out
    # rounds or episodes without a teacher is one line, nothing written
    lone = tmp_path / "lone"
    assert main(["train", "--imitation-rounds", "2", "--out", str(lone)]) == 2
    assert "need --imitate TEACHER" in capsys.readouterr().err and not lone.exists()


def test_fit_imitation_pools_runs_searches_and_writes_a_loadable_run(tmp_path: Path) -> None:
    """scripts/fit_imitation.py on two tiny DAgger runs: a search, then a pooled model."""
    import subprocess
    import sys

    from agents.cli import main

    root = Path(__file__).resolve().parents[1]
    runs = []
    for seed in (0, 1):
        out = tmp_path / f"r{seed}"
        rc = main(["train", "--imitate", "cautious", "--imitation-rounds", "1",
                   "--imitation-episodes", "2", "--timesteps", "0", "--obs-mode", "truth",
                   "--seed", str(seed), "--eval-every", "0", "--checkpoint-every", "0",
                   "--no-progress", "--out", str(out), "--env-option", "warmup=20",
                   "--n-envs", "1"])  # fmt: skip
        assert rc == 0
        runs.append(out)
    # the second run's config says another env of the same layout: the pool lists both
    doc1 = json.loads((runs[1] / "config.json").read_text())
    doc1["env_id"] = "RoundaboutDense-v0"
    (runs[1] / "config.json").write_text(json.dumps(doc1))
    pooled, search = tmp_path / "pooled", tmp_path / "search.json"
    cmd = [sys.executable, str(root / "scripts" / "fit_imitation.py"), *map(str, runs),
           "--out", str(pooled), "--search", "--grid", "16,16:50;32,32:300",
           "--search-out", str(search)]  # fmt: skip
    done = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    rec = json.loads(search.read_text())
    assert [r["net"] for r in rec["grid"]] == [[16, 16], [32, 32]]
    assert all(len(r["held_out_accuracy"]) == 2 for r in rec["grid"])
    best = max(rec["grid"], key=lambda r: r["mean"])
    doc = json.loads((pooled / "config.json").read_text())
    labels = [int(np.load(r / "imitation.npz")["actions"].size) for r in runs]
    assert doc["imitation"]["labels"] == sum(labels)
    assert doc["imitation"]["envs"] == ["Roundabout-v0", "RoundaboutDense-v0"]
    assert doc["env_id"] == "Roundabout-v0"  # the first run's
    assert doc["hyperparameters"]["policy_kwargs"]["net_arch"] == best["net"]
    assert doc["imitation"]["updates"] == best["updates"]
    # the fit saw every run's labels: its recorded accuracy is the model's on all of them
    from stable_baselines3 import PPO

    every = np.concatenate([np.load(r / "imitation.npz")["obs"] for r in runs])
    want = np.concatenate([np.load(r / "imitation.npz")["actions"] for r in runs])
    model = PPO.load(str(pooled / "model.zip"))
    pred, _ = model.predict(every, deterministic=True)
    assert doc["imitation"]["fit_accuracy"] == pytest.approx(float(np.mean(pred == want)))
    # the model holds the runs' PPO settings its config names (what --init-from goes on with)
    hyper = doc["hyperparameters"]
    assert (model.n_steps, model.ent_coef) == (hyper["n_steps"], hyper["ent_coef"]) == (256, 0.01)
    assert main(["evaluate", "--agent", str(pooled), "--episodes", "1", "--workers", "1"]) == 0
    # a run without labels, or a second write into the same --out, is one line
    again = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=False)
    assert again.returncode == 2, again.stderr
    assert (
        again.stderr.startswith("fit_imitation.py: error: ")
        and "already holds a run" in again.stderr
    )
    bad_net = subprocess.run([*cmd[:2], str(runs[0]), "--out", str(tmp_path / "n"), "--net", "abc"],
                             cwd=root, capture_output=True, text=True, check=False)  # fmt: skip
    assert bad_net.returncode == 2 and "--net wants layer sizes" in bad_net.stderr, bad_net.stderr
    assert "Traceback" not in bad_net.stderr
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "config.json").write_text((runs[0] / "config.json").read_text())
    miss = subprocess.run(
        [sys.executable, str(root / "scripts" / "fit_imitation.py"), str(bare), "--out",
         str(tmp_path / "x")], cwd=root, capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert miss.returncode != 0 and "no DAgger labels here" in miss.stderr
    # labels of another observation layout (another env's width) do not pool
    wide = tmp_path / "wide"
    wide.mkdir()
    (wide / "config.json").write_text((runs[1] / "config.json").read_text())
    d = np.load(runs[1] / "imitation.npz")
    np.savez(wide / "imitation.npz", obs=np.pad(d["obs"], ((0, 0), (0, 1))),
             actions=d["actions"], returns=d["returns"])  # fmt: skip
    mixed = subprocess.run(
        [sys.executable, str(root / "scripts" / "fit_imitation.py"), str(runs[0]), str(wide),
         "--out", str(tmp_path / "y")], cwd=root, capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert mixed.returncode != 0 and "differ in shape" in mixed.stderr, mixed.stderr
    assert not (tmp_path / "y").exists()


def test_init_from_starts_from_the_runs_weights(tmp_path: Path) -> None:
    """With learning_rate 0 PPO changes nothing: the weights are the source run's."""
    import torch
    from stable_baselines3 import PPO

    from agents.cli import main

    src = tmp_path / "src"
    common = ["--obs-mode", "truth", "--eval-every", "0", "--checkpoint-every", "0",
              "--no-progress", "--env-option", "warmup=20", "--n-envs", "1"]  # fmt: skip
    assert main(["train", "--imitate", "cautious", "--imitation-rounds", "1",
                 "--imitation-episodes", "1", "--timesteps", "0", "--out", str(src),
                 *common]) == 0  # fmt: skip
    frozen, moved = tmp_path / "frozen", tmp_path / "moved"
    assert main(["train", "--init-from", str(src), "--timesteps", "256", "--out", str(frozen),
                 "--hyperparameter", "learning_rate=0", *common]) == 0  # fmt: skip
    assert main(["train", "--init-from", str(src), "--timesteps", "256", "--out", str(moved),
                 *common]) == 0  # fmt: skip
    weights = [PPO.load(str(p / "model.zip")).policy.state_dict() for p in (src, frozen, moved)]
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    assert not all(torch.equal(weights[0][k], weights[2][k]) for k in weights[0])
    doc = json.loads((frozen / "config.json").read_text())
    assert doc["init_from"] == str(src) and doc["hyperparameters"]["learning_rate"] == 0
    # DAgger from a student that drives already goes on from round 1: it drives half the steps
    going = tmp_path / "going"
    assert main(["train", "--init-from", str(src), "--imitate", "cautious", "--imitation-rounds",
                 "2", "--imitation-episodes", "1", "--timesteps", "0", "--out", str(going),
                 *common]) == 0  # fmt: skip
    dagger = json.loads((going / "config.json").read_text())["imitation"]
    assert dagger["first_round"] == 1
    assert [(r["round"], r["beta"]) for r in dagger["rounds_record"]] == [(1, 0.5), (2, 0.25)]
    with pytest.raises(TrainingError, match="trained with obs_mode='truth', not 'measured'"):
        from agents.train import train

        train(TrainConfig(algo="ppo", obs_mode="measured", timesteps=1, init_from=str(src),
                          out=str(tmp_path / "bad"), eval_every=0, checkpoint_every=0,
                          env_options=(("warmup", 20),)))  # fmt: skip


def test_fit_copies_the_teacher_into_a_dqn_q_network() -> None:
    """DQN has no policy head: the argmax of its Q-network is fitted, and the target net follows."""
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.vec_env import DummyVecEnv

    model = DQN("MlpPolicy", DummyVecEnv([Corridor]), seed=0, verbose=0,
                policy_kwargs={"net_arch": [16, 16]})  # fmt: skip
    rng = np.random.default_rng(2)
    x = rng.random(600)
    obs = [np.array([v, 1.0 - v], dtype=np.float32) for v in x]
    actions = np.where(x > 0.5, 3, 0)
    out = fit(model, obs, actions, np.full(600, np.nan), ImitationConfig(updates=600,
              learning_rate=3e-3), rng)  # fmt: skip
    assert out["accuracy"] > 0.97
    online, target = model.q_net.state_dict(), model.q_net_target.state_dict()
    assert all(torch.equal(online[k], target[k]) for k in online)


def test_scales_follow_the_layout_and_training_seeds_are_apart(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from agents import train as train_mod
    from roundabout_env.config import RoundaboutConfig

    ego, row = train_mod.observation_scales(RoundaboutConfig(neighbour_intent=True))
    np.testing.assert_array_equal(ego, [10, 100, 100, 1, 3, 10, 10, 10])
    base = [1, 50, 50, 1, 1, 10, 1, 1, 1, 50, 50, 50, 50, 50, 50]
    np.testing.assert_array_equal(row, [*base, 1, 10, 1])  # intent, then the decision pair
    ego, row = train_mod.observation_scales(RoundaboutConfig(decision_features=False))
    assert ego.tolist() == [10, 100, 100, 1, 3] and row.tolist() == base
    seeds = []

    def fake_vec(cfg: Any, n: int, seed: int) -> Any:
        seeds.append(seed)
        raise KeyboardInterrupt  # stop before any process starts

    monkeypatch.setattr(train_mod, "_vec_env", fake_vec)
    with pytest.raises(KeyboardInterrupt):
        train_mod.train(TrainConfig(algo="ppo", obs_mode="truth", seed=3, out=str(tmp_path / "r"),
                                    env_options=(("warmup", 5),)))  # fmt: skip
    assert seeds == [train_mod.TRAIN_SEED_BASE + 3000] and seeds[0] > 10_000 + 199


def test_a_refused_start_leaves_no_run_directory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A bad hyperparameter value or start run is one line, and the new --out is not made."""
    from agents.cli import main

    common = ["--obs-mode", "truth", "--timesteps", "512", "--eval-every", "0",
              "--checkpoint-every", "0", "--no-progress", "--env-option", "warmup=5"]  # fmt: skip
    bad = tmp_path / "bad-lr"
    assert main(["train", "--hyperparameter", "learning_rate=\"abc\"", "--out", str(bad),
                 *common]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "ppo refuses the hyperparameters (learning_rate='abc')" in err and not bad.exists()
    assert "Traceback" not in err
    missing = tmp_path / "bad-start"
    assert main(["train", "--init-from", str(tmp_path / "nowhere"), "--out", str(missing),
                 *common]) == 2  # fmt: skip
    assert "--init-from: no such model" in capsys.readouterr().err and not missing.exists()
    with pytest.raises(TrainingError) as info:
        TrainConfig(algo="ppo", hyperparameters=(("learnin_rate", 1e-4),))
    assert "_init_setup_model" not in str(info.value) and "learning_rate" in str(info.value)
