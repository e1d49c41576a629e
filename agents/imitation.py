"""A PPO or DQN policy started from a scripted teacher: DAgger, before reinforcement learning.

PPO from scratch at the budgets this machine affords (40k-200k steps) learnt to drive through
but collided in 12-25% of episodes in every observation mode (README). A gap-acceptance
decision is a hard exploration problem: the reward for waiting comes many steps after the
choice, and most random entries into a gap do not crash. So a run can begin by imitating a
teacher (Ross et al., 2011, "A reduction of imitation learning and structured prediction to
no-regret online learning"), then go on with PPO from there:

1. Round 0: the teacher drives; every observation the student would see is stored with the
   teacher's action (a run from a student that drives already begins at round 1).
   Rounds 1, 2, ...: the student drives (the teacher with probability
   ``beta ** round``), and the teacher labels every state the student reaches, so the
   student learns to recover from its own mistakes (DAgger's point: plain behaviour cloning
   never sees them).
2. After each round the policy is fitted to all the labels so far (cross-entropy), and,
   for PPO, the value head to the discounted returns of the driven episodes, so the first
   PPO updates start from a critic that knows the returns and leave the policy near the
   teacher's.

The teacher is a scripted agent (:mod:`agents.scripted`) reading the ``info`` of the same
environment, that is the scene of the run's own observation mode: in ``truth`` mode ground
truth with constant-velocity futures, in ``predicted`` mode the prediction stack. The
student sees only the observation. Teachers' episodes run in the training environments'
processes (SubprocVecEnv), on the training seeds.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from agents.evaluate import outcome_of


@dataclasses.dataclass(frozen=True)
class ImitationConfig:
    """DAgger before reinforcement learning.

    Attributes:
        teacher: A scripted agent's name (``scripted-predictive``, ``cautious``).
        rounds: DAgger rounds (the first driven by the teacher).
        episodes: Episodes per round (over all training environments).
        beta: The teacher drives a step of round r with probability ``beta ** r``.
        updates: Minibatch updates of the fit after each round (over all labels so far).
        batch_size: Minibatch of the fit.
        learning_rate: Adam's step size for the fit.
        first_round: The first round's number r (0: the teacher drives it). A run that
            starts from a student that already drives (``--init-from`` a DAgger fit) goes
            on from round 1, so that student drives its share from the start and the
            labels are of the states it reaches; :func:`agents.train.train` sets it so.
    """

    teacher: str = "scripted-predictive"
    rounds: int = 4
    episodes: int = 60
    beta: float = 0.5
    updates: int = 1500
    batch_size: int = 256
    learning_rate: float = 1e-3
    first_round: int = 0

    def __post_init__(self) -> None:
        from agents.scripted import AGENTS
        from agents.train import TrainingError

        if self.teacher not in AGENTS:
            raise TrainingError(f"unknown teacher {self.teacher!r}; use one of {sorted(AGENTS)}")
        for name in ("rounds", "episodes", "updates", "batch_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise TrainingError(f"imitation {name} must be a positive integer, got {v!r}")
        if (
            isinstance(self.first_round, bool)
            or not isinstance(self.first_round, int)
            or (self.first_round < 0)
        ):
            raise TrainingError(f"imitation first_round must be >= 0, got {self.first_round!r}")
        if not 0.0 <= self.beta <= 1.0:
            raise TrainingError(f"imitation beta must be within [0, 1], got {self.beta!r}")
        if not self.learning_rate > 0.0:
            raise TrainingError(
                f"imitation learning_rate must be positive, got {self.learning_rate!r}"
            )


def _teacher(name: str, env_config: Any, action_space: Any) -> Any:
    from agents.scripted import AGENTS

    cls = AGENTS[name]
    return cls(action_space, env_config.max_accel, env_config.max_decel, env_config.decision_period)


def collect(
    model: Any,
    envs: Any,
    teachers: list[Any],
    episodes: int,
    beta: float,
    rng: np.random.Generator,
    gamma: float,
) -> dict[str, Any]:
    """Drive ``episodes`` episodes in the vector env ``envs``; the teacher labels each step.

    Returns the observations (as the model sees them), the teacher's actions, each step's
    discounted return along its driven episode, and the driven episodes' outcomes.
    """
    obs = envs.reset()
    infos = list(envs.reset_infos)
    for t in teachers:
        t.reset()
    n = envs.num_envs
    store_obs: list[Any] = []
    store_act: list[int] = []
    traj: list[list[tuple[int, float]]] = [[] for _ in range(n)]  # (index, reward)
    returns: dict[int, float] = {}
    outcomes = {"success": 0, "collision": 0, "timeout": 0}
    done_eps = 0
    steps = 0
    while done_eps < episodes:
        labels = np.array([int(teachers[i].act(None, infos[i])) for i in range(n)])
        student, _ = model.predict(obs, deterministic=True)
        drive = np.where(rng.random(n) < beta, labels, np.asarray(student).reshape(n))
        for i in range(n):
            store_obs.append(_row(obs, i))
            store_act.append(int(labels[i]))
            traj[i].append((len(store_act) - 1, 0.0))
        obs, rewards, dones, step_infos = envs.step(drive)
        steps += n
        for i in range(n):
            k, _ = traj[i][-1]
            traj[i][-1] = (k, float(rewards[i]))
            if dones[i]:
                g = 0.0
                for k, r in reversed(traj[i]):
                    g = r + gamma * g
                    returns[k] = g
                traj[i] = []
                outcomes[outcome_of(step_infos[i])] += 1
                done_eps += 1
                teachers[i].reset()
                infos[i] = envs.reset_infos[i]
            else:
                infos[i] = step_infos[i]
    # the unfinished episodes' steps have no return: left out of the value fit
    value_target = np.array([returns.get(k, np.nan) for k in range(len(store_act))])
    return {
        "obs": store_obs,
        "actions": np.array(store_act, dtype=np.int64),
        "returns": value_target,
        "outcomes": outcomes,
        "steps": steps,
    }


def save_data(path: Any, obs_rows: list[Any], actions: np.ndarray, returns: np.ndarray) -> None:
    """The labels so far to ``path`` (.npz), written to a side file first, then moved."""
    import os
    from pathlib import Path

    path = Path(path)
    stacked = _stack(obs_rows)
    arrays = (
        {f"obs_{k}": v for k, v in stacked.items()}
        if isinstance(stacked, dict)
        else {"obs": stacked}
    )
    tmp = path.with_name(f".{path.stem}.partial.npz")
    np.savez_compressed(tmp, actions=actions, returns=returns, **arrays)
    os.replace(tmp, path)


def _row(obs: Any, i: int) -> Any:
    if isinstance(obs, dict):
        return {k: np.array(v[i]) for k, v in obs.items()}
    return np.array(obs[i])


def _stack(rows: list[Any]) -> Any:
    if rows and isinstance(rows[0], dict):
        return {k: np.stack([r[k] for r in rows]) for k in rows[0]}
    return np.stack(rows)


def fit(
    model: Any,
    obs_rows: list[Any],
    actions: np.ndarray,
    returns: np.ndarray,
    cfg: ImitationConfig,
    rng: np.random.Generator,
) -> dict[str, float]:
    """Fit the policy (cross-entropy) and, for PPO, its value head (MSE) to the labels."""
    import torch
    import torch.nn.functional as F

    policy = model.policy
    threads = torch.get_num_threads()
    # one thread: the environments' processes share the CPU (with two threads on two
    # cores a minibatch update took 4x as long)
    torch.set_num_threads(1)
    policy.set_training_mode(True)
    opt = torch.optim.Adam(policy.parameters(), lr=cfg.learning_rate)
    obs_all = _stack(obs_rows)
    n = len(actions)
    has_value = hasattr(policy, "evaluate_actions")
    last = {"policy_loss": float("nan"), "value_loss": float("nan"), "accuracy": float("nan")}
    for _ in range(cfg.updates):
        idx = rng.integers(0, n, min(cfg.batch_size, n))
        batch = (
            {k: v[idx] for k, v in obs_all.items()} if isinstance(obs_all, dict) else obs_all[idx]
        )
        obs_t, _ = policy.obs_to_tensor(batch)
        act_t = torch.as_tensor(actions[idx], device=policy.device)
        if has_value:
            values, log_prob, _ = policy.evaluate_actions(obs_t, act_t)
            loss = -log_prob.mean()
            target = torch.as_tensor(returns[idx], dtype=torch.float32, device=policy.device)
            known = ~torch.isnan(target)
            v_loss = (
                F.mse_loss(values.flatten()[known], target[known])
                if bool(known.any())
                else torch.zeros((), device=policy.device)
            )
            total = loss + 0.5 * v_loss
        else:  # DQN: the Q-network's argmax is the policy; fit its logits
            q = policy.q_net(obs_t)
            loss = F.cross_entropy(q, act_t)
            v_loss = torch.zeros(())
            total = loss
        opt.zero_grad()
        total.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
        opt.step()
        last["policy_loss"] = float(loss.detach())
        last["value_loss"] = float(v_loss.detach())
    policy.set_training_mode(False)
    torch.set_num_threads(threads)
    with torch.no_grad():
        pred = []
        for start in range(0, n, 4096):
            sl = slice(start, start + 4096)
            part = (
                {k: v[sl] for k, v in obs_all.items()} if isinstance(obs_all, dict) else obs_all[sl]
            )
            a, _ = model.predict(part, deterministic=True)
            pred.append(np.asarray(a).reshape(-1))
    last["accuracy"] = float(np.mean(np.concatenate(pred) == actions)) if n else float("nan")
    if hasattr(model, "q_net_target"):
        model.q_net_target.load_state_dict(model.q_net.state_dict())
    return last


def imitate(
    model: Any,
    envs: Any,
    env_config: Any,
    cfg: ImitationConfig,
    seed: int,
    log: Any = None,
    data_path: Any = None,
) -> dict[str, Any]:
    """Run the DAgger rounds on ``model`` in ``envs``; returns a record of each round.

    With ``data_path``, the labels are saved there after each round (``.npz``: ``obs`` (or
    ``obs_<key>`` for dict observations), ``actions``, ``returns``), so a fit can be redone
    or studied without driving again.
    """
    rng = np.random.default_rng(seed)
    teachers = [_teacher(cfg.teacher, env_config, envs.action_space) for _ in range(envs.num_envs)]
    gamma = float(getattr(model, "gamma", 0.99))
    obs_rows: list[Any] = []
    actions = np.zeros(0, dtype=np.int64)
    returns = np.zeros(0)
    record: list[dict[str, Any]] = []
    steps = 0
    for r in range(cfg.first_round, cfg.first_round + cfg.rounds):
        beta = cfg.beta**r
        got = collect(model, envs, teachers, cfg.episodes, beta, rng, gamma)
        obs_rows += got["obs"]
        actions = np.concatenate([actions, got["actions"]])
        returns = np.concatenate([returns, got["returns"]])
        steps += got["steps"]
        losses = fit(model, obs_rows, actions, returns, cfg, rng)
        if data_path is not None:
            save_data(data_path, obs_rows, actions, returns)
        entry = {"round": r, "beta": beta, "labels": len(actions), **got["outcomes"], **losses}
        record.append(entry)
        if log is not None:
            log(entry)
    return {"rounds": record, "steps": steps}
