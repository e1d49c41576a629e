"""Ray: `evaluate --ray` against the local run, and RLlib training into a run `evaluate` loads."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="the ray extra is not installed")

from agents import cli  # noqa: E402
from agents.evaluate import EvaluationError, agent_spec, evaluate  # noqa: E402
from agents.on_ray import connected, evaluate_on_ray, make_rllib_env  # noqa: E402
from agents.train import TrainConfig, TrainingError  # noqa: E402

FAST = ["--env-option", "warmup=5.0"]


def _cli(args: list[str], **env: str) -> subprocess.CompletedProcess[str]:
    """The command in a process of its own, with a time limit: Ray's own wait never ends."""
    code = "import sys; from agents.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          timeout=120, env={**os.environ, **env})  # fmt: skip


def test_an_address_where_no_ray_answers_is_one_line_at_once(tmp_path: Path) -> None:
    res = _cli(["evaluate", "--ray", "127.0.0.1:1", "--agent", "cautious", "--episodes", "2"])
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == (
        "roundabout evaluate: error: 127.0.0.1:1: no Ray cluster answers there (Connection "
        "refused); start one with `ray start --head` and give the address it prints"
    )
    out = tmp_path / "run"
    res = _cli(["train", "--engine", "rllib", "--out", str(out), "--timesteps", "10", *FAST],
               RAY_ADDRESS="no-such-host.invalid:6379")  # fmt: skip
    assert res.returncode == 2, res.stderr
    assert "error: RAY_ADDRESS=no-such-host.invalid:6379: no Ray cluster answers" in res.stderr
    assert not (out / "config.json").exists()  # nothing half-made to --resume from


def test_train_hands_the_ray_address_to_rllib(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import agents.on_ray as on_ray

    seen = []

    def spy(cfg, out, doc, resume, address=None):  # type: ignore[no-untyped-def]
        seen.append(address)
        return {**doc, "trained_timesteps": 0, "wall_seconds": 0.0}

    monkeypatch.setattr(on_ray, "train_rllib", spy)
    assert cli.main(["train", "--engine", "rllib", "--obs-mode", "truth", *FAST, "--out",
                     str(tmp_path / "r"), "--timesteps", "10", "--no-progress",
                     "--ray-address", "10.1.2.3:6379"]) == 0  # fmt: skip
    assert seen == ["10.1.2.3:6379"]


def test_the_run_of_an_rllib_final_checkpoint_is_its_parent(tmp_path: Path) -> None:
    from agents.train import _run_dir, load_run_config

    (tmp_path / "run" / "rllib").mkdir(parents=True)
    doc = {"engine": "rllib", "algo": "ppo", "obs_mode": "truth", "env_id": "Roundabout-v0"}
    (tmp_path / "run" / "config.json").write_text(json.dumps(doc))
    assert _run_dir(tmp_path / "run" / "rllib") == tmp_path / "run"
    assert load_run_config(tmp_path / "run" / "rllib")["engine"] == "rllib"


@pytest.fixture(scope="module")
def local_ray():  # type: ignore[no-untyped-def]
    """One local Ray (2 CPUs) for the module: each start costs about 10 s here."""
    with connected(None, 2, RuntimeError) as r:
        yield r


def test_evaluate_on_ray_gives_the_local_runs_json(local_ray, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    common = ["evaluate", "--agent", "scripted-predictive", "--agent", "cautious",
              "--seeds", "0-4", *FAST]  # fmt: skip
    assert cli.main([*common, "--json", str(tmp_path / "local.json")]) == 0
    assert cli.main([*common, "--ray", "--workers", "2", "--json", str(tmp_path / "ray.json")]) == 0
    local = json.loads((tmp_path / "local.json").read_text())
    on_ray = json.loads((tmp_path / "ray.json").read_text())
    assert on_ray["seeds"] == [0, 1, 2, 3, 4]
    assert on_ray == local  # episode for episode, summaries and paired differences too
    outcomes = {e["outcome"] for eps in local["episodes"].values() for e in eps}
    assert outcomes <= {"success", "collision", "timeout"} and "success" in outcomes


def test_actors_spread_the_seeds_and_keep_their_order(local_ray) -> None:  # type: ignore[no-untyped-def]
    spec = agent_spec("scripted-cv", env_options=[("warmup", 5.0)])
    seeds = [9, 3, 7]
    got = evaluate_on_ray(spec, seeds, workers=2)
    assert [r.seed for r in got] == seeds
    assert got == evaluate(spec, seeds, workers=1)


def test_an_actors_error_comes_back_as_the_evaluation_error(local_ray, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(
        json.dumps({"engine": "rllib", "algo": "ppo", "obs_mode": "truth",
                    "env_id": "Roundabout-v0", "env_options": {"warmup": 5.0}})
    )  # fmt: skip
    spec = agent_spec(str(run))
    with pytest.raises(EvaluationError, match="not an RLlib checkpoint"):
        evaluate_on_ray(spec, [0, 1], workers=2)


def test_rllib_env_is_flat_scaled_and_registered_for_the_runners() -> None:
    env = make_rllib_env("Roundabout-v0", {"obs_format": "dict", "warmup": 5.0})
    try:
        assert isinstance(env.observation_space, gym.spaces.Box)
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        raw = gym.make("Roundabout-v0", obs_format="dict", warmup=5.0)
        want, _ = raw.reset(seed=0)
        raw.close()
        # the speed (ego feature 0) divided by its scale, 10 m/s
        assert obs[0] == pytest.approx(want["ego"][0] / 10.0)
    finally:
        env.close()


def test_rllib_options_are_checked_before_anything_starts(tmp_path: Path) -> None:
    with pytest.raises(TrainingError, match="trains ppo only"):
        TrainConfig(algo="dqn", engine="rllib", out=str(tmp_path / "x"))
    with pytest.raises(TrainingError, match="needs --engine rllib"):
        TrainConfig(algo="ppo", ray_address="auto", out=str(tmp_path / "x"))
    with pytest.raises(TrainingError, match="unknown engine"):
        TrainConfig(algo="ppo", engine="tf", out=str(tmp_path / "x"))
    assert not (tmp_path / "x").exists()


TRAIN = ["train", "--engine", "rllib", "--algo", "ppo", "--obs-mode", "truth", "--n-envs", "2",
         *FAST, "--checkpoint-every", "500", "--no-progress"]  # fmt: skip


@pytest.fixture(scope="module")
def rllib_run(local_ray, tmp_path_factory):  # type: ignore[no-untyped-def]
    """A run of two iterations (2 runners x 256 steps each), given a relative --out."""
    base = tmp_path_factory.mktemp("rllib")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(base)
        assert cli.main([*TRAIN, "--out", "run", "--timesteps", "600"]) == 0
    return base / "run"


def _progress_steps(out: Path) -> list[int]:
    rows = (out / "progress.csv").read_text().splitlines()
    assert rows[0].split(",")[0] == "env_steps"
    return [int(float(r.split(",")[0])) for r in rows[1:]]


def test_rllib_trains_checkpoints_and_resumes_from_its_checkpoint(rllib_run: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = rllib_run
    doc = json.loads((out / "config.json").read_text())
    assert doc["engine"] == "rllib" and doc["algo"] == "ppo"
    assert doc["trained_timesteps"] == 1024 and doc["versions"]["ray"] == ray.__version__
    assert doc["hyperparameters"]["train_batch_size_per_learner"] == 512
    assert (out / "rllib").is_dir() and sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "step_1024", "step_512"]  # fmt: skip
    assert any((out / "tb").iterdir())  # TensorBoard event file
    assert _progress_steps(out) == [512, 1024]

    assert cli.main([*TRAIN, "--out", str(out), "--timesteps", "1500", "--resume"]) == 0
    resumed = json.loads((out / "config.json").read_text())
    assert resumed["trained_timesteps"] == 1536 and resumed["resumed_from"] == 1024
    assert resumed["wall_seconds"] > doc["wall_seconds"]
    # one more iteration, counting on from the checkpoint's steps (a fresh start would
    # have sampled 512 and 1024 again)
    assert _progress_steps(out) == [512, 1024, 1536]
    assert cli.main(["train", "--algo", "ppo", "--obs-mode", "truth", "--out", str(out),
                     "--timesteps", "2000", "--resume", *FAST]) == 2  # fmt: skip
    assert "trained with engine='rllib', not 'sb3'" in capsys.readouterr().err


def test_evaluate_loads_the_run_and_its_checkpoints(rllib_run: Path, tmp_path: Path) -> None:
    report = tmp_path / "eval.json"
    assert cli.main(["evaluate", "--agent", str(rllib_run), "--agent", str(rllib_run /
                     "checkpoints" / "step_512"), "--seeds", "0-1", "--workers", "1",
                     "--json", str(report), *FAST]) == 0  # fmt: skip
    episodes = json.loads(report.read_text())["episodes"]
    assert [len(v) for v in episodes.values()] == [2, 2]


def test_rllib_policy_acts_as_its_module_says(rllib_run: Path) -> None:
    """The action evaluate takes is the argmax of the module's logits (an independent pass)."""
    import torch
    from ray.rllib.core.rl_module.rl_module import RLModule

    from agents.train import load_model

    env = make_rllib_env("Roundabout-v0", {"obs_mode": "truth", "warmup": 5.0})
    try:
        policy = load_model(rllib_run, env)
        module = RLModule.from_checkpoint(
            str(rllib_run / "rllib" / "learner_group" / "learner" / "rl_module" / "default_policy")
        )
        obs, _ = env.reset(seed=3)
        actions = []
        for _ in range(10):
            logits = module.forward_inference({"obs": torch.as_tensor(obs[None])})
            want = int(np.argmax(logits["action_dist_inputs"][0].detach().numpy()))
            got, _ = policy.predict(obs, deterministic=True)
            assert got == want
            actions.append(got)
            obs, *_ = env.step(got)
        # a Dict observation is flattened as RLlib's env runner saw it
        from agents.train import wrap_for_training

        as_dict = wrap_for_training(gym.make("Roundabout-v0", obs_mode="truth", warmup=5.0,
                                             obs_format="dict"))  # fmt: skip
        dict_policy = load_model(rllib_run, as_dict)
        dict_obs, _ = as_dict.reset(seed=4)
        flat = gym.spaces.flatten(as_dict.observation_space, dict_obs)
        assert dict_policy.predict(dict_obs)[0] == policy.predict(flat)[0]
        as_dict.close()
        bad = make_rllib_env("Roundabout-v0", {"obs_mode": "truth", "neighbours": 3})
        with pytest.raises(EvaluationError, match="trained for observations"):
            load_model(rllib_run, bad)
        bad.close()
    finally:
        env.close()
