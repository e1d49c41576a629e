"""Search the reinforcement learning after DAgger: PPO and DQN settings, and the reward weights.

The learnt agents begin as DAgger copies of the scripted predictive agent
(:mod:`agents.imitation`, pooled by ``scripts/fit_imitation.py``). This script asks whether
reinforcement learning from there, with some setting of the algorithm or of the reward's
weights, makes a better driver. Each candidate in :data:`CANDIDATES` is

- ``dagger-only``: the start run itself, no reinforcement learning;
- a PPO run of ``--steps`` environment steps from the start run's weights (``init_from``),
  with its learning rate, entropy coefficient, clip range and reward weights
  (:class:`roundabout_env.config.RewardWeights`: ``collision``, ``time``,
  ``harsh_braking``) and the env it trains in;
- a DQN run: DAgger of its own (DQN's Q-network, :func:`agents.imitation.fit`) for
  ``--dqn-rounds`` rounds, then ``--steps`` of DQN.

Training environments are seeded from :data:`agents.train.TRAIN_SEED_BASE`; every
candidate is scored on the tuning seeds ``--first-seed`` on (default 20000) of
``Roundabout-v0`` and of ``RoundaboutDense-v0``, ``--episodes`` each, which are disjoint
from the evaluation seeds 0-199 of the README's results. The score is the mean over the two
envs of success minus 3 x collisions (rates; a collision costs more than a timeout), ties
broken by time to exit. SAC is not a candidate: its actions are continuous and the
teacher's labels discrete, so it would start from nothing, and PPO from nothing at 40,000
steps reached only 68-84% success (README, "Before imitation: PPO alone").

Writes every candidate's settings, wall time and scores to ``--record`` (JSON; candidates
already there with their run directory in ``--out`` are not run again) and prints a
Markdown table, best first. Usage::

    python scripts/tune_agents.py --init RUN --out runs/tuning --record FILE.json
        [--steps 12288] [--episodes 50] [--candidates NAME,NAME] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

from agents.evaluate import EvaluationError, agent_spec, evaluate, summarise, write_json
from agents.imitation import ImitationConfig
from agents.train import TrainConfig, TrainingError, load_run_config, train

#: The envs every candidate is scored in.
SCORE_ENVS = ("Roundabout-v0", "RoundaboutDense-v0")

#: name -> settings: ``algo`` (ppo), ``hyper`` (algorithm settings over the start run's),
#: ``reward`` (reward weights over the defaults), ``env`` (the training env, Roundabout-v0).
CANDIDATES: dict[str, dict[str, Any]] = {
    "dagger-only": {"algo": None},
    "ppo-lr1e-5": {"hyper": {"learning_rate": 1e-5, "ent_coef": 0.0}},
    "ppo-lr3e-5": {"hyper": {"learning_rate": 3e-5, "ent_coef": 0.0}},
    "ppo-lr1e-4": {"hyper": {"learning_rate": 1e-4, "ent_coef": 0.0}},
    "ppo-lr3e-5-ent0.01-clip0.1": {
        "hyper": {"learning_rate": 3e-5, "ent_coef": 0.01, "clip_range": 0.1}
    },
    "ppo-lr3e-5-collision-20": {
        "hyper": {"learning_rate": 3e-5, "ent_coef": 0.0},
        "reward": {"collision": -20.0},
    },
    "ppo-lr3e-5-time-0.05-harsh-0.5": {
        "hyper": {"learning_rate": 3e-5, "ent_coef": 0.0},
        "reward": {"time": -0.05, "harsh_braking": -0.5},
    },
    "ppo-lr3e-5-dense": {
        "hyper": {"learning_rate": 3e-5, "ent_coef": 0.0},
        "env": "RoundaboutDense-v0",
    },
    # from its own DAgger copy, with little exploration: eps 0.1 down to 0.02
    "dqn-dagger": {
        "algo": "dqn",
        "hyper": {
            "learning_rate": 1e-5,
            "exploration_initial_eps": 0.1,
            "exploration_final_eps": 0.02,
            "exploration_fraction": 0.2,
        },
    },
}


def score(summaries: dict[str, dict[str, Any]]) -> float:
    """Mean over the envs of success minus 3 x collisions (rates), the search's objective."""
    per_env = [s["success_rate"] - 3.0 * s["collision_rate"] for s in summaries.values()]
    return float(sum(per_env) / len(per_env))


def _exit_time(summary: dict[str, Any]) -> float:
    """Mean time to exit, s; infinite without a success (NaN would not sort)."""
    t = float(summary["mean_time_to_exit"])
    return math.inf if math.isnan(t) else t


def _train(
    name: str, spec: dict[str, Any], args: argparse.Namespace, start: dict[str, Any]
) -> Path:
    """The candidate's run directory, trained (the start run itself for dagger-only)."""
    if spec.get("algo", "ppo") is None:
        return Path(args.init)
    run = Path(args.out) / name
    algo = spec.get("algo", "ppo")
    options: dict[str, Any] = dict(start.get("env_options", {}))
    if "reward" in spec:
        options["reward"] = {**options.get("reward", {}), **spec["reward"]}
    hyper = dict(spec.get("hyper", {}))
    imitation = None
    if algo == "dqn":  # DQN starts from its own DAgger (a PPO model's weights do not load)
        imitation = ImitationConfig(rounds=args.dqn_rounds, episodes=args.dqn_episodes)
        net = start.get("hyperparameters", {}).get("policy_kwargs", {}).get("net_arch")
        if net:
            hyper["policy_kwargs"] = {"net_arch": net}
    cfg = TrainConfig(
        algo=algo,
        obs_mode=start["obs_mode"],
        timesteps=args.steps,
        n_envs=args.workers,
        seed=0,
        out=str(run),
        env_id=spec.get("env", "Roundabout-v0"),
        env_options=tuple(sorted(options.items())),
        eval_every=0,
        checkpoint_every=0,
        progress=False,
        imitation=imitation,
        hyperparameters=tuple(sorted(hyper.items())),
        init_from=None if algo == "dqn" else str(args.init),
    )
    train(cfg)
    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--init", type=Path, required=True, help="the DAgger run PPO starts from")
    ap.add_argument("--out", type=Path, required=True, help="folder of the candidates' runs")
    ap.add_argument("--record", type=Path, required=True, help="the search's JSON record")
    ap.add_argument("--steps", type=int, default=12_288, help="RL steps per candidate")
    ap.add_argument("--episodes", type=int, default=50, help="tuning episodes per env")
    ap.add_argument("--first-seed", type=int, default=20_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dqn-rounds", type=int, default=3)
    ap.add_argument("--dqn-episodes", type=int, default=40)
    ap.add_argument("--candidates", default=",".join(CANDIDATES))
    args = ap.parse_args()
    names = [n for n in args.candidates.split(",") if n]
    unknown = sorted(set(names) - set(CANDIDATES))
    if unknown:
        raise SystemExit(f"unknown candidate(s) {unknown}; known: {sorted(CANDIDATES)}")
    if args.first_seed < 200:
        raise SystemExit("--first-seed: the tuning seeds must not overlap evaluation seeds 0-199")
    try:
        start = load_run_config(args.init)
    except EvaluationError as exc:
        raise SystemExit(f"--init: {exc}") from None
    if start["algo"] != "ppo":
        raise SystemExit(f"--init {args.init}: a PPO run, not {start['algo']}")
    seeds = list(range(args.first_seed, args.first_seed + args.episodes))
    record: dict[str, Any] = {}
    if args.record.exists():
        try:
            record = json.loads(args.record.read_text())
        except json.JSONDecodeError as exc:
            raise SystemExit(f"{args.record}: not a search record ({exc})") from None
    record.setdefault("candidates", {})
    record.update(
        init=str(args.init), steps=args.steps, tuning_seeds=[seeds[0], seeds[-1]],
        score_envs=list(SCORE_ENVS), objective="mean over envs of success - 3 x collisions",
    )  # fmt: skip
    for name in names:
        spec = CANDIDATES[name]
        done = record["candidates"].get(name)
        if done and (spec.get("algo", "ppo") is None or (args.out / name / "model.zip").exists()):
            print(f"{name}: in the record already")
            continue
        t0 = time.perf_counter()
        try:
            run = _train(name, spec, args, start)
        except TrainingError as exc:
            raise SystemExit(f"{name}: {exc}") from None
        wall = time.perf_counter() - t0
        summaries = {}
        for env_id in SCORE_ENVS:
            s = summarise(evaluate(agent_spec(str(run), env_id=env_id), seeds, args.workers))
            summaries[env_id] = {
                k: s[k] for k in ("success_rate", "collision_rate", "mean_time_to_exit",
                                  "harsh_braking_per_episode")
            }  # fmt: skip
        record["candidates"][name] = {
            "settings": spec,
            "run": str(run),
            "train_minutes": wall / 60.0,
            "scores": summaries,
            "score": score(summaries),
        }
        write_json(record, args.record)
        print(f"{name}: score {record['candidates'][name]['score']:.3f}", flush=True)
    rows = sorted(
        record["candidates"].items(),
        key=lambda kv: (-kv[1]["score"], _exit_time(kv[1]["scores"][SCORE_ENVS[0]])),
    )
    record["chosen"] = rows[0][0]
    write_json(record, args.record)
    head = " | ".join(f"{e} success / coll. % / exit s" for e in SCORE_ENVS)
    print(f"| candidate | {head} | score | train min |\n|---|---|---|---|---|")
    for name, r in rows:
        cells = " | ".join(
            f"{100 * s['success_rate']:.0f} / {100 * s['collision_rate']:.0f} / "
            f"{s['mean_time_to_exit']:.1f}"
            for s in (r["scores"][e] for e in SCORE_ENVS)
        )
        print(f"| {name} | {cells} | {r['score']:.3f} | {r['train_minutes']:.1f} |")
    print(f"chosen: {record['chosen']} -> {args.record}")


if __name__ == "__main__":
    from agents.cli import run_script

    run_script(main, __file__)
