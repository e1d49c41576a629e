"""rl_zoo3 trains and replays an agent with the README's commands and hyperparams/*.yml.

The commands are read from the README's bash blocks (as tests/test_readme.py reads them), so
the README, the hyperparameter files and what is tested cannot drift apart.
"""

import csv
import shlex
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import pytest

import roundabout_env
from agents.train import TrainConfig, hyperparameters, wrap_for_training

from .test_readme import readme_commands

pytest.importorskip("rl_zoo3", reason="rl_zoo3 is not installed: pip install -e '.[zoo]'")
import yaml  # installed with rl_zoo3

ROOT = Path(__file__).resolve().parents[1]
#: Keys of a hyperparams/*.yml entry that are rl_zoo3's own, not the algorithm's.
ZOO_KEYS = {
    "policy",
    "n_timesteps",
    "n_envs",
    "env_kwargs",
    "env_wrapper",
    "normalize",
    "monitor_kwargs",
}


def _zoo_line(module: str) -> list[str]:
    """The README's one ``python -m <module>`` command line, as argv."""
    lines = [
        line.split(" #")[0]
        for line in readme_commands((ROOT / "README.md").read_text())
        if line.startswith(f"python -m {module} ")
    ]
    assert len(lines) == 1, f"the README should have one `python -m {module}` line: {lines}"
    argv = shlex.split(lines[0])
    argv[0] = sys.executable
    return argv


def _set(argv: list[str], flag: str, value: str) -> list[str]:
    """``argv`` with ``flag``'s value replaced (the flag must be there)."""
    assert flag in argv, f"the README's command has no {flag}: {argv}"
    i = argv.index(flag)
    return [*argv[: i + 1], value, *argv[i + 2 :]]


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_hyperparams_are_those_of_roundabout_train(algo: str) -> None:
    """Every registered id has an entry, with `roundabout train`'s settings and no others."""
    conf = yaml.safe_load((ROOT / "hyperparams" / f"{algo}.yml").read_text())
    assert set(conf) == set(roundabout_env.ENV_IDS)
    defaults = TrainConfig(algo=algo)
    want = hyperparameters(algo, defaults.n_envs)
    for env_id, entry in conf.items():
        assert entry["policy"] == "MlpPolicy", env_id
        assert entry["n_envs"] == defaults.n_envs and entry["n_timesteps"] == defaults.timesteps
        assert entry["env_kwargs"] == defaults.options, env_id
        assert entry["env_wrapper"] == "agents.train.wrap_for_training"
        assert entry["normalize"] is False
        assert entry["monitor_kwargs"] == "dict(info_keywords=('is_success',))"  # success rates
        algo_keys = {k: v for k, v in entry.items() if k not in ZOO_KEYS}
        if "policy_kwargs" in algo_keys:
            algo_keys["policy_kwargs"] = eval(algo_keys["policy_kwargs"])  # as rl_zoo3 does
        assert algo_keys == want, env_id


# about 50 s on this 2-core machine: train 2048 steps (about 25 s), replay 200 (about 15 s)
def test_rl_zoo3_trains_and_enjoys_with_the_readme_commands(tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    train = _zoo_line("rl_zoo3.train")
    assert "--vec-env" in train and train[train.index("--vec-env") + 1] == "subproc"
    train = _set(train, "-f", str(tmp_path))
    train = _set(train, "-n", "2048")
    # a short warm-up, added to the README's own env options (--env-kwargs replaces the file's)
    i = train.index("--env-kwargs")
    train.insert(i + 1, "warmup:5.0")
    t0 = time.perf_counter()
    res = subprocess.run(train, cwd=ROOT, capture_output=True, text=True, check=False)
    took = time.perf_counter() - t0
    assert res.returncode == 0, f"{shlex.join(train)}\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
    print(f"rl_zoo3.train, 2048 steps: {took:.1f} s")

    env_id = train[train.index("--env") + 1]
    algo = train[train.index("--algo") + 1]
    runs = sorted((tmp_path / algo).glob(f"{env_id}_*"))
    assert len(runs) == 1, runs
    run = runs[0]
    model_zip = run / f"{env_id}.zip"
    assert model_zip.is_file(), sorted(p.name for p in run.iterdir())
    model = PPO.load(model_zip, device="cpu")
    assert model.num_timesteps >= 2048
    # trained on the scaled observations of `roundabout train`, from the file's settings
    env = wrap_for_training(gym.make(env_id, obs_mode="truth"))
    assert model.observation_space == env.observation_space
    assert model.action_space == env.action_space == gym.spaces.Discrete(4)
    env.close()
    assert (model.n_steps, model.batch_size, model.ent_coef) == (256, 64, 0.01)
    with (run / "0.monitor.csv").open() as f:
        next(f)  # the JSON header line
        episodes = list(csv.DictReader(f))
    assert episodes and "is_success" in episodes[0], episodes[:1]

    enjoy = _set(_zoo_line("rl_zoo3.enjoy"), "-f", str(tmp_path))
    assert "--no-render" in enjoy
    res = subprocess.run(enjoy, cwd=ROOT, capture_output=True, text=True, check=False)
    assert res.returncode == 0, f"{shlex.join(enjoy)}\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
    assert f"Loading {model_zip}" in res.stdout, res.stdout[-2000:]
    # an episode ended in the 200 steps (at most 120), with the env's info["is_success"]
    assert "Success rate:" in res.stdout, res.stdout[-2000:]
