"""Train ego agents with stable-baselines3 (PPO, SAC, DQN) or RLlib (PPO) on the roundabout envs.

A run directory holds everything a run makes::

    runs/NAME/config.json      what was trained, on what, how long it took (read back by
                               ``roundabout evaluate`` and ``--resume``)
    runs/NAME/model.zip        the final model
    runs/NAME/best/            the best model of the periodic evaluations
    runs/NAME/checkpoints/     a checkpoint every ``checkpoint_every`` steps
    runs/NAME/evaluations.npz  the periodic evaluations (SB3's EvalCallback)
    runs/NAME/imitation.npz    with imitation: the DAgger labels (agents.imitation)
    runs/NAME/tb/              TensorBoard logs, when tensorboard is installed

With ``engine="rllib"`` the run is RLlib's (:mod:`agents.on_ray` lists its files).

Training environments run one per subprocess (libsumo allows one SUMO per process), and
so does the evaluation environment, so the main process holds none. Observations are
divided by fixed scales (:class:`ScaledObservation`: metres by 50, speeds by 10, ...), so
no running statistics need saving beside the model. SAC needs continuous actions and is
given ``action_type="continuous"``; DQN discrete ones.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import json
import os
import platform
import time
from contextlib import closing
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

ALGOS = ("ppo", "sac", "dqn")
ENGINES = ("sb3", "rllib")
CONFIG = "config.json"
MODEL = "model.zip"
IMITATION_DATA = "imitation.npz"

#: Fixed divisors of the observation components (see RoundaboutEnv's docstring).
EGO_SCALE = np.array([10.0, 100.0, 100.0, 1.0, 3.0], dtype=np.float32)
NEIGHBOUR_SCALE = np.array(
    [1.0, 50.0, 50.0, 1.0, 1.0, 10.0, 1.0, 1.0, 1.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0],
    dtype=np.float32,
)
#: ... of the neighbour intent (a probability) ...
INTENT_SCALE = np.array([1.0], dtype=np.float32)
#: ... and of the decision features: times (s) and the braking margin (m) by 10, the
#: probability by 1.
EGO_DECISION_SCALE = np.array([10.0, 10.0, 10.0], dtype=np.float32)
NEIGHBOUR_DECISION_SCALE = np.array([10.0, 1.0], dtype=np.float32)


def observation_scales(config: Any) -> tuple[np.ndarray, np.ndarray]:
    """(ego, neighbour row) divisors for an env of ``config``'s layout."""
    ego, row = [EGO_SCALE], [NEIGHBOUR_SCALE]
    if config.neighbour_intent:
        row.append(INTENT_SCALE)
    if config.decision_features:
        ego.append(EGO_DECISION_SCALE)
        row.append(NEIGHBOUR_DECISION_SCALE)
    return np.concatenate(ego), np.concatenate(row)


class TrainingError(ValueError):
    """A run cannot be started, resumed or loaded (bad options, missing files)."""


class ScaledObservation(gym.ObservationWrapper[Any, Any, Any]):
    """Divides each observation component by a fixed scale, so most lie within +-3."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        space = env.observation_space
        config = env.unwrapped.config  # type: ignore[attr-defined]
        k = config.neighbours
        ego, row = observation_scales(config)
        if isinstance(space, spaces.Dict):
            self._scale: Any = {"ego": ego, "neighbours": row[None, :]}
            self.observation_space = spaces.Dict(
                {key: self._scaled_box(sub, self._scale[key]) for key, sub in space.spaces.items()}
            )
        else:
            if not isinstance(space, spaces.Box):
                raise TypeError(f"cannot scale observations of {space}")
            self._scale = np.concatenate([ego, np.tile(row, k)])
            self.observation_space = self._scaled_box(space, self._scale)

    @staticmethod
    def _scaled_box(space: Any, scale: np.ndarray) -> spaces.Box:
        if not isinstance(space, spaces.Box):
            raise TypeError(f"cannot scale observations of {space}")
        low = (space.low / scale).astype(np.float32)
        high = (space.high / scale).astype(np.float32)
        return spaces.Box(low, high, space.shape, np.float32)

    def observation(self, observation: Any) -> Any:
        """The observation divided by the scales."""
        if isinstance(observation, dict):
            return {k: (v / self._scale[k]).astype(np.float32) for k, v in observation.items()}
        return (observation / self._scale).astype(np.float32)


def wrap_for_training(env: gym.Env[Any, Any]) -> gym.Env[Any, Any]:
    """The wrappers every trained model sees, in training and in evaluation."""
    return ScaledObservation(env)


def _make_env(env_id: str, options: dict[str, Any]) -> gym.Env[Any, Any]:
    from stable_baselines3.common.monitor import Monitor

    import roundabout_env  # noqa: F401  (registers the ids in the subprocess)

    return Monitor(wrap_for_training(gym.make(env_id, **options)))


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        algo: ``ppo``, ``sac`` or ``dqn``.
        obs_mode: The env's observation mode.
        timesteps: Total environment steps to train for.
        n_envs: Parallel training environments (one process each).
        seed: Seeds the model and the environments.
        out: Run directory.
        env_id: Registered environment id.
        env_options: Further env options (``gym.make`` keywords).
        eval_every: Steps between periodic evaluations (0: none).
        eval_episodes: Episodes per periodic evaluation.
        checkpoint_every: Steps between checkpoints (0: none).
        progress: Show a progress bar (RLlib: a line per training iteration).
        engine: ``sb3`` (stable-baselines3) or ``rllib`` (Ray RLlib, PPO only).
        ray_address: The Ray cluster an RLlib run joins (None: ``RAY_ADDRESS``, else
            a local Ray).
        imitation: DAgger from a scripted teacher before the reinforcement learning
            (:mod:`agents.imitation`; PPO and DQN), or None.
        hyperparameters: Settings that replace :func:`hyperparameters`' (constructor
            keywords of the algorithm, e.g. ``learning_rate``).
        init_from: A run (or model file) of the same algorithm and observation mode whose
            weights the run starts from (e.g. a pooled DAgger fit), or None. Its
            settings are kept but for those in ``hyperparameters``; its network too.
    """

    algo: str
    obs_mode: str = "predicted"
    timesteps: int = 100_000
    n_envs: int = 2
    seed: int = 0
    out: str = "runs/default"
    env_id: str = "Roundabout-v0"
    env_options: tuple[tuple[str, Any], ...] = ()
    eval_every: int = 10_000
    eval_episodes: int = 10
    checkpoint_every: int = 10_000
    progress: bool = True
    engine: str = "sb3"
    ray_address: str | None = None
    imitation: Any = None
    hyperparameters: tuple[tuple[str, Any], ...] = ()
    init_from: str | None = None

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise TrainingError(f"unknown engine {self.engine!r}; use one of {ENGINES}")
        if self.engine == "rllib" and self.algo != "ppo":
            raise TrainingError(f"--engine rllib trains ppo only, not {self.algo}")
        if self.ray_address is not None and self.engine != "rllib":
            raise TrainingError("a Ray address needs --engine rllib")
        if self.algo not in ALGOS:
            raise TrainingError(f"unknown algorithm {self.algo!r}; use one of {ALGOS}")
        for name in ("timesteps", "n_envs"):
            v = getattr(self, name)
            # with imitation, 0 steps of reinforcement learning is a run: the teacher's copy
            least = 0 if name == "timesteps" and self.imitation is not None else 1
            if isinstance(v, bool) or not isinstance(v, int) or v < least:
                raise TrainingError(
                    f"{name} must be an integer >= {least}, got {v!r}"
                    + (" (0 only with imitation)" if name == "timesteps" else "")
                )
        for name in ("eval_every", "eval_episodes", "checkpoint_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise TrainingError(f"{name} must be an integer >= 0, got {v!r}")
        given = dict(self.env_options)
        needs = "continuous" if self.algo == "sac" else "discrete"
        if given.get("action_type", needs) != needs:
            raise TrainingError(
                f"{self.algo} needs action_type {needs!r}; drop the env option "
                f"action_type={given['action_type']!r}"
            )
        if given.get("obs_mode", self.obs_mode) != self.obs_mode:
            raise TrainingError("give the observation mode with --obs-mode, not as an env option")
        check_env_id(self.env_id, TrainingError)
        if self.imitation is not None and (self.algo == "sac" or self.engine != "sb3"):
            raise TrainingError("imitation needs discrete actions: --algo ppo or dqn, engine sb3")
        if self.hyperparameters:
            import inspect

            known = set(inspect.signature(_algo_class(self.algo).__init__).parameters)
            known -= {"self", "policy", "env", "seed", "verbose", "tensorboard_log", "device"}
            known = {k for k in known if not k.startswith("_") and not k.endswith("_class")}
            bad = sorted({k for k, _ in self.hyperparameters} - known)
            if bad:
                raise TrainingError(
                    f"unknown {self.algo} hyperparameter(s) {bad}; known: {sorted(known)}"
                )

    @property
    def settings(self) -> dict[str, Any]:
        """The algorithm's settings: :func:`hyperparameters` with the run's own over them."""
        out = hyperparameters(self.algo, self.n_envs)
        out.update(dict(self.hyperparameters))
        return out

    @property
    def options(self) -> dict[str, Any]:
        """The env options, observation mode and action type included."""
        opts = dict(self.env_options)
        opts["obs_mode"] = self.obs_mode
        opts["action_type"] = "continuous" if self.algo == "sac" else "discrete"
        # recorded in config.json, so a model keeps its layout if the default changes
        opts.setdefault("decision_features", True)
        return opts


def check_env_id(env_id: str, error: type[Exception]) -> None:
    """Raise ``error`` naming the known ids if ``env_id`` is not registered."""
    import roundabout_env  # registers the ids

    if env_id not in gym.registry:
        known = sorted(roundabout_env.ENV_IDS)
        raise error(f"unknown environment id {env_id!r}; the roundabout ids are {known}")


def hyperparameters(algo: str, n_envs: int) -> dict[str, Any]:
    """The algorithm settings used (SB3 defaults except where said).

    PPO: 256 steps per env per update (episodes last 30-120 decisions), batch 64, entropy
    coefficient 0.01 (without it the policy collapsed onto "keep speed" early in trial
    runs); a 64-64 network. DQN: a replay buffer of 50k and learning from step 1000.
    """
    if algo == "ppo":
        return {
            "n_steps": 256,
            "batch_size": 64,
            "ent_coef": 0.01,
            "gamma": 0.99,
            "policy_kwargs": {"net_arch": [64, 64]},
        }
    if algo == "dqn":
        return {
            "buffer_size": 50_000,
            "learning_starts": 1000,
            "exploration_fraction": 0.3,
            "policy_kwargs": {"net_arch": [64, 64]},
        }
    return {
        "buffer_size": 100_000,
        "learning_starts": 1000,
        "policy_kwargs": {"net_arch": [64, 64]},
    }


def _algo_class(algo: str) -> Any:
    from stable_baselines3 import DQN, PPO, SAC

    return {"ppo": PPO, "sac": SAC, "dqn": DQN}[algo]


def _versions() -> dict[str, str]:
    import stable_baselines3
    import torch

    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gym.__version__,
    }


def _vec_env(cfg: TrainConfig, n: int, seed: int) -> Any:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    make = functools.partial(_make_env, cfg.env_id, cfg.options)
    vec = SubprocVecEnv([make] * n)
    vec.seed(seed)
    return vec


#: What a vectorised env's pipe raises once a worker process has died (its own error, in
#: that process, is printed to stderr by stable-baselines3's worker).
_WORKER_GONE = (EOFError, BrokenPipeError, ConnectionResetError)

#: Training environments are seeded from here on (1000 apart per training seed), so no
#: training episode starts like an evaluation seed (0-199 in the README's experiments) or
#: the periodic evaluations' (10000 + seed).
TRAIN_SEED_BASE = 1_000_000


def train(cfg: TrainConfig, resume: bool = False) -> dict[str, Any]:
    """Train (or resume) a run; returns its saved config document.

    Raises:
        TrainingError: Bad options, an existing run without ``resume``, or a run to resume
            that does not match ``cfg``.
    """
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback

    from agents.evaluate import write_json

    out = Path(cfg.out)
    cfg_path = out / CONFIG
    prior: dict[str, Any] | None = None
    if resume:
        prior = load_run_config(out)
        prior.setdefault("engine", "sb3")
        for key in ("engine", "algo", "obs_mode", "env_id"):
            if prior[key] != getattr(cfg, key):
                raise TrainingError(
                    f"{cfg_path}: the run was trained with {key}={prior[key]!r}, "
                    f"not {getattr(cfg, key)!r}"
                )
    elif cfg_path.exists():
        raise TrainingError(f"{out} already holds a run; use --resume or another --out")
    # a missing or mismatched start fails before any process starts
    start = _start_config(cfg) if cfg.init_from is not None and not resume else None
    # check the options before starting processes or writing anything: a bad one (or a
    # net that is no usable roundabout) fails here, in this process, in one line
    with closing(gym.make(cfg.env_id, **cfg.options)):
        pass
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TrainingError(
            f"{out}: cannot create the run directory ({exc.strerror or exc})"
        ) from None
    if not os.access(out, os.W_OK):
        raise TrainingError(f"cannot write to {out}")
    if cfg.engine == "rllib":
        from agents.on_ray import make_rllib_env

        with closing(make_rllib_env(cfg.env_id, cfg.options)) as env:
            doc = _config_doc(cfg, env, prior)
        from agents.on_ray import rllib_hyperparameters, train_rllib

        doc["hyperparameters"] = rllib_hyperparameters(cfg.n_envs)  # written once Ray is up

        return train_rllib(cfg, out, doc, resume, cfg.ray_address)
    algo_cls = _algo_class(cfg.algo)
    envs = _vec_env(cfg, cfg.n_envs, TRAIN_SEED_BASE + 1000 * cfg.seed)
    eval_env = _vec_env(cfg, 1, cfg.seed + 10_000) if cfg.eval_every else None
    tb = str(out / "tb") if importlib.util.find_spec("tensorboard") is not None else None
    try:
        if resume:
            model = algo_cls.load(_resume_file(out), env=envs, tensorboard_log=tb)
            done_before = int(model.num_timesteps)
        else:
            try:
                model = _new_model(cfg, algo_cls, envs, tb)
            except TrainingError:
                if created and not any(out.iterdir()):
                    out.rmdir()  # made for this run, nothing in it: a failed start leaves none
                raise
            done_before = 0
        doc = _config_doc(cfg, envs, prior)
        if start is not None:
            doc["hyperparameters"] = {
                **start.get("hyperparameters", {}),
                **dict(cfg.hyperparameters),
            }
        write_json(doc, cfg_path)
        if cfg.imitation is not None and not resume:
            doc["imitation"] = _imitate(cfg, model, envs)
            doc["wall_seconds"] = float(doc["wall_seconds"]) + doc["imitation"]["wall_seconds"]
            write_json(doc, cfg_path)
        callbacks: list[Any] = []
        per_env = max(1, cfg.n_envs)
        if cfg.checkpoint_every:
            callbacks.append(
                CheckpointCallback(
                    max(1, cfg.checkpoint_every // per_env),
                    str(out / "checkpoints"),
                    name_prefix="model",
                )
            )
        if eval_env is not None:
            callbacks.append(
                EvalCallback(
                    eval_env,
                    n_eval_episodes=cfg.eval_episodes,
                    eval_freq=max(1, cfg.eval_every // per_env),
                    best_model_save_path=str(out / "best"),
                    log_path=str(out),
                    deterministic=True,
                    verbose=0,
                )
            )
        remaining = cfg.timesteps - done_before
        t0 = time.perf_counter()
        interrupted = False
        try:
            if remaining > 0:
                model.learn(
                    remaining,
                    callback=CallbackList(callbacks),
                    progress_bar=cfg.progress,
                    reset_num_timesteps=not resume,
                    tb_log_name=cfg.algo,
                )
        except KeyboardInterrupt:
            interrupted = True  # keep what was learnt: save below, resumable
        wall = time.perf_counter() - t0
        _save_model(model, out / MODEL)
        doc["trained_timesteps"] = int(model.num_timesteps)
        doc["wall_seconds"] = float(doc.get("wall_seconds", 0.0)) + wall
        doc["interrupted"] = interrupted
        write_json(doc, cfg_path)
        if interrupted:
            raise KeyboardInterrupt
        return doc
    except _WORKER_GONE as exc:
        kept = " (the DAgger labels so far are in it)" if (out / IMITATION_DATA).exists() else ""
        raise TrainingError(
            f"a training environment's process stopped ({type(exc).__name__}); its own error "
            f"is printed above. {out}{kept} keeps what the run wrote before"
        ) from None
    finally:
        for vec in (envs, eval_env):
            if vec is not None:
                try:
                    vec.close()
                except _WORKER_GONE:
                    pass  # a worker that died has nothing left to close


def _new_model(cfg: TrainConfig, algo_cls: Any, envs: Any, tb: str | None) -> Any:
    """The run's model: started from ``cfg.init_from``, or new with the run's settings.

    Raises:
        TrainingError: A setting the algorithm refuses (a wrong type or value), or a start
            that does not fit the run.
    """
    if cfg.init_from is not None:
        return _load_start(cfg, envs, tb)
    policy = "MultiInputPolicy" if isinstance(envs.observation_space, spaces.Dict) else "MlpPolicy"
    try:
        return algo_cls(policy, envs, seed=cfg.seed, verbose=0, tensorboard_log=tb, **cfg.settings)
    except (AssertionError, TypeError, ValueError) as exc:
        given = ", ".join(f"{k}={v!r}" for k, v in cfg.hyperparameters) or "the defaults"
        raise TrainingError(
            f"{cfg.algo} refuses the hyperparameters ({given}): {exc or type(exc).__name__}"
        ) from None


def _start_config(cfg: TrainConfig) -> dict[str, Any]:
    """The config of ``cfg.init_from``, checked: a run of the same algorithm and mode.

    Raises:
        TrainingError: Missing, unreadable, or trained with another algorithm or mode.
    """
    src = Path(str(cfg.init_from))
    try:
        doc = load_run_config(src)
    except Exception as exc:  # EvaluationError: missing or unreadable
        raise TrainingError(f"--init-from: {exc}") from None
    for key in ("algo", "obs_mode"):
        if doc[key] != getattr(cfg, key):
            raise TrainingError(
                f"--init-from {src}: trained with {key}={doc[key]!r}, not {getattr(cfg, key)!r}"
            )
    return doc


def _load_start(cfg: TrainConfig, envs: Any, tb: str | None) -> Any:
    """The model of ``cfg.init_from``, for ``envs``, with the run's own settings over its.

    :func:`train` has checked the start with :func:`_start_config` already.
    """
    src = Path(str(cfg.init_from))
    file = src / MODEL if src.is_dir() else src
    over = {k: v for k, v in cfg.hyperparameters if k != "policy_kwargs"}
    try:
        model = _algo_class(cfg.algo).load(
            str(file), env=envs, tensorboard_log=tb, device="cpu", custom_objects=over
        )
    except (OSError, ValueError) as exc:  # a missing file, or other spaces
        raise TrainingError(f"--init-from {src}: cannot start from it ({exc})") from None
    model.set_random_seed(cfg.seed)
    return model


def _imitate(cfg: TrainConfig, model: Any, envs: Any) -> dict[str, Any]:
    """DAgger from the run's teacher (:mod:`agents.imitation`); the record for config.json."""
    from agents.imitation import imitate
    from roundabout_env.config import RoundaboutConfig

    t0 = time.perf_counter()

    def log(entry: dict[str, Any]) -> None:
        if cfg.progress:
            print(
                f"imitation round {entry['round']}: {entry['labels']} labels in all, driven "
                f"{entry['success']} success / {entry['collision']} collision / "
                f"{entry['timeout']} timeout, fit accuracy {entry['accuracy']:.3f}",
                flush=True,
            )

    imitation = cfg.imitation
    if cfg.init_from is not None and imitation.first_round == 0:
        # the start run's policy drives already: DAgger goes on from round 1 with it
        imitation = dataclasses.replace(imitation, first_round=1)
    got = imitate(
        model,
        envs,
        RoundaboutConfig.from_options(cfg.options),
        imitation,
        cfg.seed,
        log,
        data_path=Path(cfg.out) / IMITATION_DATA,
    )
    return {
        **dataclasses.asdict(imitation),
        "steps": got["steps"],
        "rounds_record": got["rounds"],
        "wall_seconds": time.perf_counter() - t0,
    }


def _config_doc(cfg: TrainConfig, envs: Any, prior: dict[str, Any] | None) -> dict[str, Any]:
    doc = dict(prior or {})
    doc.update(
        {
            "engine": cfg.engine,
            "algo": cfg.algo,
            "obs_mode": cfg.obs_mode,
            "env_id": cfg.env_id,
            "env_options": {k: v for k, v in cfg.options.items() if k != "obs_mode"},
            "timesteps": cfg.timesteps,
            "n_envs": cfg.n_envs,
            "seed": cfg.seed,
            "hyperparameters": cfg.settings,
            "init_from": cfg.init_from,
            "wrappers": ["ScaledObservation"],
            "observation_space": str(envs.observation_space),
            "action_space": str(envs.action_space),
            "versions": _versions(),
            "cpu_count": os.cpu_count(),
        }
    )
    doc.setdefault("wall_seconds", 0.0)
    return doc


def _save_model(model: Any, path: Path) -> None:
    """Save atomically: a crash mid-save leaves the previous model in place."""
    tmp = path.with_name(f".{path.stem}.partial.zip")
    model.save(str(tmp))
    os.replace(tmp, path)


def _resume_file(out: Path) -> Path:
    ckpts = sorted(
        (out / "checkpoints").glob("model_*_steps.zip"),
        key=lambda p: int(p.stem.split("_")[1]),
    )
    final = out / MODEL
    if ckpts and (not final.exists() or ckpts[-1].stat().st_mtime > final.stat().st_mtime):
        return ckpts[-1]
    if final.exists():
        return final
    raise TrainingError(f"{out}: nothing to resume (no {MODEL} and no checkpoints)")


def _run_dir(path: Path) -> Path:
    """The run directory of a model path (the directory, its model or a checkpoint)."""
    if path.is_dir() and (path / CONFIG).exists():
        return path
    if path.parent.name in ("checkpoints", "best"):
        return path.parent.parent
    if path.is_dir() and path.name == "rllib":  # an RLlib run's final checkpoint
        return path.parent
    return path if path.is_dir() else path.parent


def load_run_config(path: Path) -> dict[str, Any]:
    """The ``config.json`` of the run a model path belongs to.

    Raises:
        agents.evaluate.EvaluationError: The path or its config is missing or unreadable.
    """
    from agents.evaluate import EvaluationError

    path = Path(path)
    if not path.exists():
        raise EvaluationError(f"no such model: {path}")
    cfg_path = _run_dir(path) / CONFIG
    try:
        doc: dict[str, Any] = json.loads(cfg_path.read_text())
    except FileNotFoundError:
        raise EvaluationError(
            f"{path}: no {CONFIG} beside it (not a run made by `roundabout train`)"
        ) from None
    except (OSError, json.JSONDecodeError) as exc:
        raise EvaluationError(f"{cfg_path}: unreadable ({exc})") from None
    for key in ("algo", "obs_mode", "env_id"):
        if key not in doc:
            raise EvaluationError(f"{cfg_path}: no {key!r} entry")
    return doc


def load_model(path: Path, env: gym.Env[Any, Any]) -> Any:
    """Load a trained model for ``env`` (wrapped as in training), checking the spaces.

    Raises:
        agents.evaluate.EvaluationError: Missing file, or a model made for other spaces.
    """
    from agents.evaluate import EvaluationError

    doc = load_run_config(path)
    if doc.get("engine", "sb3") == "rllib":
        return _load_rllib(Path(path), env)
    file = Path(path)
    if file.is_dir():
        file = file / MODEL
    if not file.exists():
        raise EvaluationError(f"no such model: {file}")
    try:
        model = _algo_class(doc["algo"]).load(str(file), device="cpu")
    except Exception as exc:
        raise EvaluationError(f"{file}: cannot load a {doc['algo']} model ({exc})") from None
    if model.observation_space != env.observation_space:
        raise EvaluationError(
            f"{file}: the model was trained for observations {model.observation_space}, "
            f"but the environment gives {env.observation_space}"
        )
    if model.action_space != env.action_space:
        raise EvaluationError(
            f"{file}: the model acts in {model.action_space}, the environment expects "
            f"{env.action_space}"
        )
    return model


def _load_rllib(path: Path, env: gym.Env[Any, Any]) -> Any:
    """The policy of an RLlib run (its final checkpoint, or the checkpoint ``path`` names)."""
    from agents.evaluate import EvaluationError
    from agents.on_ray import FINAL, RLlibPolicy

    ckpt = path / FINAL if (path / FINAL).is_dir() else path
    try:
        policy = RLlibPolicy(ckpt, env)
    except ImportError:
        raise EvaluationError(
            f'{path}: an RLlib run; loading it needs Ray: pip install -e ".[ray]"'
        ) from None
    want = env.observation_space
    if isinstance(want, spaces.Dict):
        want = spaces.flatten_space(want)
    if policy.observation_space != want:
        raise EvaluationError(
            f"{ckpt}: the policy was trained for observations {policy.observation_space}, "
            f"but the environment gives {want}"
        )
    if policy.action_space != env.action_space:
        raise EvaluationError(
            f"{ckpt}: the policy acts in {policy.action_space}, the environment expects "
            f"{env.action_space}"
        )
    return policy
