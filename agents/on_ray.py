"""Ray: evaluation episodes as actors on a cluster, and PPO training with RLlib.

Needs the ``ray`` extra (``pip install -e ".[ray]"``: Ray with RLlib; RLlib pins
gymnasium 1.2.2, on which the environment works as on 1.4).

**Where Ray runs.** ``address=None`` joins the cluster that ``RAY_ADDRESS`` names, else
starts a Ray on this machine for the call and stops it afterwards; ``"auto"`` joins the
cluster this machine is part of (``ray start``); ``"HOST:PORT"`` joins that one. On a
cluster (``ray start --head`` on one machine, ``ray start --address HEAD:6379`` on the
others), every machine needs roundabout-gym installed, the same version: actors import it
there.

**Evaluation** (:func:`evaluate_on_ray`, ``roundabout evaluate --ray``): one actor per
worker (one CPU each), each holding one :class:`agents.evaluate.EpisodeRunner` (its own
environment, so its own SUMO in its own process), fed seeds from a pool as it finishes
them. Results come back in seed order, episode for episode those of a local run on the
same seeds (``tests/test_ray.py`` compares them).

**Training** (:func:`train_rllib`, ``roundabout train --engine rllib --algo ppo``): RLlib's
PPO on its new API stack, with ``n_envs`` env runners (each an actor with one environment
and so one SUMO), the observations scaled as for stable-baselines3
(:func:`agents.train.wrap_for_training`) and a ``Dict`` observation flattened, so RLlib's
default encoder takes it. The run directory::

    runs/NAME/config.json     as for SB3 runs, with "engine": "rllib"
    runs/NAME/rllib/          the final RLlib checkpoint (Algorithm.save_to_path)
    runs/NAME/checkpoints/    a checkpoint every ``checkpoint_every`` steps
    runs/NAME/tb/             TensorBoard scalars (tensorboardX) per training iteration
    runs/NAME/progress.csv    the same scalars as a table, a row per iteration (appended
                              on --resume, so its steps count on from the checkpoint's)

``--resume`` restores the final (or else the latest) checkpoint and trains on to
``timesteps``. ``roundabout evaluate --agent runs/NAME`` loads the policy's RLModule
from the checkpoint (:class:`RLlibPolicy`); no Ray cluster is needed for that.

The hyperparameters are the SB3 run's (:func:`agents.train.hyperparameters`) in RLlib's
names: 256 steps per env runner per iteration, minibatches of 64, 10 epochs, learning
rate 3e-4, gamma 0.99, GAE lambda 0.95, clip 0.2, entropy coefficient 0.01, a 64-64
network.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import logging
import os
import shutil
import socket
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

if TYPE_CHECKING:
    from agents.evaluate import AgentSpec, EpisodeResult
    from agents.train import TrainConfig

FINAL = "rllib"
PROGRESS = "progress.csv"
PROGRESS_COLUMNS = ("env_steps", "episode_return_mean", "episode_len_mean", "policy_loss",
                    "vf_loss", "entropy")  # fmt: skip
CHECKPOINTS = "checkpoints"
#: Where the policy's RLModule lies inside an RLlib algorithm checkpoint.
MODULE_PATH = ("learner_group", "learner", "rl_module", "default_policy")


@contextlib.contextmanager
def _quiet(logger: str) -> Iterator[None]:
    """Only errors from ``logger`` while the block runs (RLlib's warnings about itself)."""
    log = logging.getLogger(logger)
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        log.setLevel(level)


def require_ray(error: type[Exception]) -> Any:
    """The ``ray`` module, or ``error`` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise error('Ray is not installed: pip install -e ".[ray]" (Ray with RLlib)') from None
    return ray


@contextlib.contextmanager
def connected(address: str | None, num_cpus: int | None, error: type[Exception]) -> Iterator[Any]:
    """Ray, connected for the block: to ``address``, ``RAY_ADDRESS``, or a local one.

    A local Ray started here gets ``num_cpus`` CPUs (all of this machine's if None, and
    at least ``num_cpus``) and is stopped after the block; a cluster joined is left
    running. A Ray this process already runs is used as it is.
    """
    ray = require_ray(error)
    if ray.is_initialized():
        yield ray
        return
    kwargs: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": False,
        "logging_level": logging.ERROR,
        # the workers import the project from where this process found it
        "runtime_env": {"env_vars": {"PYTHONPATH": _pythonpath()}},
    }
    if address is None and not os.environ.get("RAY_ADDRESS"):
        # "local": a new Ray of this process's own, even where `ray start` left one
        # (ray.init() would join it, or fail on a stale record of one that has gone)
        kwargs["address"] = "local"
        kwargs["num_cpus"] = max(num_cpus or 0, os.cpu_count() or 1)
    else:
        kwargs["address"] = address
        _check_reachable(address or os.environ["RAY_ADDRESS"], address is None, error)
    try:
        ray.init(**kwargs)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        where = address or os.environ.get("RAY_ADDRESS") or "a local Ray"
        raise error(f"cannot start or join Ray ({where}): {exc}") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def _check_reachable(address: str, from_env: bool, error: type[Exception]) -> None:
    """Raise ``error`` if nothing listens at a ``HOST:PORT`` Ray address (5 s at most).

    ``ray.init`` on an address where nothing listens retries for ever, printing its C++
    client's warnings; this says in one line what is wrong instead. ``auto`` and other
    forms are left to Ray.
    """
    where = f"RAY_ADDRESS={address}" if from_env else address
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit() or address == "auto":
        return
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=5.0):
            pass
    except OSError as exc:
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise error(
            f"{where}: no Ray cluster answers there ({reason}); start one with "
            "`ray start --head` and give the address it prints"
        ) from None


def ray_version() -> str:
    """The installed Ray's version."""
    return str(require_ray(RuntimeError).__version__)


def _pythonpath() -> str:
    root = str(Path(__file__).resolve().parent.parent)
    return os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)


# ---------------------------------------------------------------------- evaluation
def evaluate_on_ray(
    spec: AgentSpec, seeds: Sequence[int], workers: int | None = None
) -> list[EpisodeResult]:
    """Run ``spec`` on every seed as Ray actors (Ray must be connected); seed order.

    ``workers`` actors (default: one per CPU of the cluster, at most one per seed), each
    with its own environment, take seeds from a pool as they finish.

    Raises:
        agents.evaluate.EvaluationError: As a local run does (the actor's error is
            raised here as the same type).
    """
    from agents.evaluate import EvaluationError

    ray = require_ray(EvaluationError)  # Any: Ray's own annotations are partial

    seeds = [int(s) for s in seeds]
    if not seeds:
        return []
    n = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
    runner = ray.remote(num_cpus=1)(_Runner)
    actors = [runner.remote(spec) for _ in range(min(n, len(seeds)))]
    try:
        pool = ray.util.ActorPool(actors)
        return list(pool.map(lambda actor, seed: actor.run.remote(seed), seeds))
    except ray.exceptions.RayTaskError as exc:
        raise exc.as_instanceof_cause() from None
    finally:
        for actor in actors:
            ray.kill(actor)


class _Runner:
    """An actor's :class:`agents.evaluate.EpisodeRunner`, made at its first episode.

    Made there rather than in ``__init__``: an error in an actor's constructor reaches
    the caller as Ray's ``ActorDiedError`` without its cause, one in a call as itself.
    """

    def __init__(self, spec: AgentSpec) -> None:
        self.spec = spec
        self.runner: Any = None

    def run(self, seed: int) -> EpisodeResult:
        from agents.evaluate import EpisodeRunner

        if self.runner is None:
            self.runner = EpisodeRunner(self.spec)
        return self.runner.run(seed)  # type: ignore[no-any-return]


# ---------------------------------------------------------------------- training
def make_rllib_env(env_id: str, env_config: Any) -> gym.Env[Any, Any]:
    """The environment an RLlib env runner steps: scaled, and flat if it was a Dict."""
    import roundabout_env  # noqa: F401  (registers the ids in the env runner's process)
    from agents.train import wrap_for_training

    env = wrap_for_training(gym.make(env_id, **dict(env_config)))
    if isinstance(env.observation_space, spaces.Dict):
        env = gym.wrappers.FlattenObservation(env)
    return env


def register_envs() -> None:
    """Register every id of :data:`roundabout_env.ENV_IDS` with RLlib, under that id.

    Then ``PPOConfig().environment("Roundabout-v0", env_config={...})`` finds it in every
    env runner (a plain ``gym.make`` there fails: the runner never imported the package).
    """
    from ray.tune.registry import register_env

    from roundabout_env import ENV_IDS

    for env_id in ENV_IDS:
        register_env(env_id, functools.partial(make_rllib_env, env_id))


def rllib_hyperparameters(n_envs: int) -> dict[str, Any]:
    """RLlib's PPO settings: the SB3 run's (:func:`agents.train.hyperparameters`) renamed."""
    from agents.train import hyperparameters

    hp = hyperparameters("ppo", n_envs)
    return {
        "rollout_fragment_length": hp["n_steps"],
        "train_batch_size_per_learner": hp["n_steps"] * n_envs,
        "minibatch_size": hp["batch_size"],
        "num_epochs": 10,  # SB3's n_epochs default
        "lr": 3e-4,  # SB3's default
        "gamma": hp["gamma"],
        "lambda_": 0.95,  # SB3's gae_lambda default
        "clip_param": 0.2,  # SB3's clip_range default
        "entropy_coeff": hp["ent_coef"],
        "fcnet_hiddens": hp["policy_kwargs"]["net_arch"],
    }


def _ppo_config(cfg: TrainConfig) -> Any:
    ppo: Any = importlib.import_module("ray.rllib.algorithms.ppo")
    hp = rllib_hyperparameters(cfg.n_envs)
    runner_keys = ("rollout_fragment_length", "fcnet_hiddens")
    training = {k: v for k, v in hp.items() if k not in runner_keys}
    return (
        ppo.PPOConfig()
        .api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)
        .environment(cfg.env_id, env_config=cfg.options)
        .env_runners(
            num_env_runners=cfg.n_envs,
            num_envs_per_env_runner=1,
            rollout_fragment_length=hp["rollout_fragment_length"],
        )
        .training(**training)
        .rl_module(model_config={"fcnet_hiddens": hp["fcnet_hiddens"]})
        .learners(num_learners=0)
        # a runner that fails ends the run, with its error: a restart would hide a broken
        # env (and Ray logs an error line for actors it may restart)
        .fault_tolerance(restart_failed_env_runners=False)
        .debugging(seed=cfg.seed)
    )


def _progress_row(path: Path, steps: int, runners: dict[str, Any], learner: dict[str, Any]) -> None:
    """Append an iteration's scalars to ``progress.csv`` (its header first, if new)."""
    values = {**runners, **learner, "env_steps": steps}
    new = not path.exists()
    with path.open("a") as f:
        if new:
            f.write(",".join(PROGRESS_COLUMNS) + "\n")
        f.write(",".join(f"{float(values.get(k, float('nan'))):g}" for k in PROGRESS_COLUMNS))
        f.write("\n")


def _latest_checkpoint(out: Path) -> Path | None:
    if (out / FINAL).is_dir():
        return out / FINAL
    steps = sorted((out / CHECKPOINTS).glob("step_*"), key=lambda p: int(p.name[5:]))
    return steps[-1] if steps else None


def _save(algo: Any, path: Path) -> None:
    """Save atomically: a crash mid-save leaves the previous checkpoint in place."""
    tmp = path.with_name(path.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    algo.save_to_path(str(tmp.resolve()))  # RLlib reads a relative path as a bad URI
    old = path.with_name(path.name + ".old")
    if path.exists():
        path.rename(old)
    tmp.rename(path)
    shutil.rmtree(old, ignore_errors=True)


def train_rllib(
    cfg: TrainConfig, out: Path, doc: dict[str, Any], resume: bool, address: str | None = None
) -> dict[str, Any]:
    """Train PPO with RLlib into ``out``; ``doc`` is the run's config document to complete.

    Raises:
        agents.train.TrainingError: Not PPO, Ray missing, no checkpoint to resume from.
    """
    from agents.evaluate import write_json
    from agents.train import CONFIG, TrainingError

    start = _latest_checkpoint(out) if resume else None
    if resume and start is None:
        raise TrainingError(f"{out}: no RLlib checkpoint to resume from")
    # RLlib warns on every build that PPO runs on its new API stack, which is chosen here
    logging.getLogger("ray.rllib.algorithms.algorithm_config").setLevel(logging.ERROR)
    with connected(address, cfg.n_envs + 1, TrainingError):
        write_json(doc, out / CONFIG)
        register_envs()
        from ray.rllib.algorithms.algorithm import Algorithm
        from tensorboardX import SummaryWriter

        algo = (
            Algorithm.from_checkpoint(str(start.resolve()))
            if start
            else _ppo_config(cfg).build_algo()
        )
        writer = SummaryWriter(str(out / "tb"))
        t0, wall0 = time.perf_counter(), float(doc.get("wall_seconds", 0.0))
        steps = done_before = int(doc.get("trained_timesteps", 0))
        every = cfg.checkpoint_every
        saved = steps // every if every else 0  # checkpoints due so far, counted in steps
        try:
            while steps < cfg.timesteps:
                result = algo.train()
                steps = int(result["num_env_steps_sampled_lifetime"])
                runners = result.get("env_runners", {})
                for key in ("episode_return_mean", "episode_len_mean"):
                    if key in runners and np.isfinite(runners[key]):
                        writer.add_scalar(f"rollout/{key}", float(runners[key]), steps)
                learner = result.get("learners", {}).get("default_policy", {})
                for key in ("policy_loss", "vf_loss", "entropy"):
                    if key in learner:
                        writer.add_scalar(f"train/{key}", float(learner[key]), steps)
                _progress_row(out / PROGRESS, steps, runners, learner)
                if cfg.progress:
                    ret = runners.get("episode_return_mean", float("nan"))
                    print(f"{steps}/{cfg.timesteps} steps, mean episode return {ret:.2f}")
                if every and steps // every > saved:
                    _save(algo, out / CHECKPOINTS / f"step_{steps}")
                    saved = steps // every
            _save(algo, out / FINAL)
        finally:
            writer.close()
            algo.stop()
    doc["trained_timesteps"] = steps
    doc["versions"]["ray"] = ray_version()
    doc["wall_seconds"] = wall0 + time.perf_counter() - t0
    doc["resumed_from"] = done_before if resume else None
    write_json(doc, out / CONFIG)
    return doc


class RLlibPolicy:
    """An RLlib run's policy (its RLModule), with SB3's ``predict`` (for evaluation)."""

    def __init__(self, checkpoint: Path, env: gym.Env[Any, Any]) -> None:
        from ray.rllib.core.rl_module.rl_module import RLModule

        from agents.evaluate import EvaluationError

        path = checkpoint.joinpath(*MODULE_PATH)
        if not path.is_dir():
            raise EvaluationError(f"{checkpoint}: not an RLlib checkpoint (no {path})")
        # RLlib's own checkpoint loader builds the module in a way it calls deprecated
        with _quiet("ray._common.deprecation"):
            self.module = RLModule.from_checkpoint(str(path.resolve()))
        self.observation_space = self.module.observation_space
        self.action_space = self.module.action_space
        self._flatten = isinstance(env.observation_space, spaces.Dict)
        self._space = env.observation_space

    def predict(self, obs: Any, deterministic: bool = True) -> tuple[Any, None]:
        """The policy's most likely action (the mean, for continuous actions)."""
        import torch

        if self._flatten:
            obs = spaces.flatten(self._space, obs)
        batch = torch.as_tensor(np.asarray(obs, dtype=np.float32)[None])
        with torch.no_grad():
            logits = self.module.forward_inference({"obs": batch})["action_dist_inputs"][0]
        if isinstance(self.action_space, spaces.Discrete):
            return int(torch.argmax(logits)), None
        box = self.action_space
        assert isinstance(box, spaces.Box)
        mean = logits[: logits.shape[0] // 2].numpy()
        return np.clip(mean, box.low, box.high), None
