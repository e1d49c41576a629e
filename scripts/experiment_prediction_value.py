"""Experiment: what is the prediction stack worth to an ego agent?

Trains in each observation mode (``truth``, ``measured``, ``predicted``), several
training seeds each, with the same budget: DAgger from the scripted gap-acceptance agent
reading that mode's scene (``--imitation-rounds`` x ``--imitation-episodes`` episodes,
:mod:`agents.imitation`), then ``--timesteps`` of PPO (``--timesteps 0``: none; with
``--imitation-rounds 0``, PPO alone as before). Then evaluates on the same evaluation
seeds: the scripted gap acceptance agent on the prediction stack (``scripted-predictive``),
the same agent on measurements with constant-velocity extrapolation (``scripted-cv``), the
cautious baseline and every trained model; on ``Roundabout-v0``, where they were trained,
and without retraining on each ``--transfer`` env. Writes the table as Markdown, the full
results as JSON and a bar chart per env. Runs that are already trained (a ``config.json``
with its timesteps done) are reused, so a second call only evaluates. Usage::

    python scripts/experiment_prediction_value.py [--timesteps 0] [--train-seeds 0,1,2]
        [--imitation-rounds 5] [--imitation-episodes 50] [--episodes 200]
        [--transfer-episodes 100]
        [--transfer RoundaboutThreeArm-v0,RoundaboutTwoLane-v0] [--out runs/experiment]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from agents.evaluate import (
    EpisodeResult,
    agent_spec,
    evaluate,
    paired_difference,
    plot,
    report,
    table,
    write_json,
)
from agents.imitation import ImitationConfig
from agents.train import TrainConfig, train

MODES = ("truth", "measured", "predicted")
#: The policy network: two layers of 128 (the default 64-64 fitted the teacher's labels
#: to 91% after six DAgger rounds in a trial).
NET = (128, 128)
SCRIPTED = ("scripted-predictive", "scripted-cv", "cautious")


def _trained(run: Path, timesteps: int) -> bool:
    try:
        doc = json.loads((run / "config.json").read_text())
    except (OSError, ValueError):
        return False
    return int(doc.get("trained_timesteps", 0)) >= timesteps and (run / "model.zip").exists()


def _paired_rows(doc: dict[str, Any]) -> str:
    nan = (float("nan"), float("nan"))

    def cell(d: dict[str, Any], key: str, scale: float, fmt: str) -> str:
        lo, hi = d.get(f"{key}_ci95", nan)
        v = d.get(key, float("nan"))
        return f"{format(scale * v, fmt)} [{format(scale * lo, fmt)}, {format(scale * hi, fmt)}]"

    pairs = [
        f"| {pair} | {cell(d, 'success_rate_difference', 100, '+.1f')} | "
        f"{cell(d, 'collision_rate_difference', 100, '+.1f')} | "
        f"{cell(d, 'time_to_exit_difference', 1, '+.2f')} | "
        f"{cell(d, 'harsh_braking_difference', 1, '+.2f')} | {d['both_succeeded']} |"
        for pair, d in doc.get("paired", {}).items()
    ]
    return (
        "\n\nPaired differences against the first agent (same seeds; 95% bootstrap CI):\n\n"
        "| pair | success, pp | collision rate, pp | time to exit, s | harsh brakes/ep "
        "| seeds both finished |\n|---|---|---|---|---|---|\n" + "\n".join(pairs) + "\n"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=0, help="PPO steps after the imitation")
    ap.add_argument("--train-seeds", default="0,1,2")
    ap.add_argument("--imitation-rounds", type=int, default=5, help="0: no imitation")
    ap.add_argument("--imitation-episodes", type=int, default=50)
    ap.add_argument("--transfer", default="RoundaboutThreeArm-v0,RoundaboutTwoLane-v0")
    ap.add_argument("--transfer-episodes", type=int, default=100)
    ap.add_argument(
        "--train-only", default=None, metavar="MODES",
        help="train the runs of these modes (comma-separated) and stop: to train in "
        "several processes, then evaluate with a call without it",
    )  # fmt: skip
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/experiment")
    ap.add_argument(
        "--report-only", action="store_true",
        help="write results.md again from the results-*.json of an earlier call",
    )  # fmt: skip
    args = ap.parse_args()
    out = Path(args.out)
    if args.report_only:
        found = sorted(out.glob("results-*.json"))
        if not found:
            raise SystemExit(f"{out}: no results-*.json to report")
        loaded = [json.loads(p.read_text()) for p in found]
        docs = {
            d.get("env_id") or p.stem.removeprefix("results-") + "-v0": d
            for d, p in zip(loaded, found, strict=True)
        }
        # Roundabout-v0 first, where the models were trained
        write_report(out, dict(sorted(docs.items(), key=lambda kv: kv[0] != "Roundabout-v0")))
        return
    out.mkdir(parents=True, exist_ok=True)
    seeds = [int(s) for s in args.train_seeds.split(",")]
    imitation = None
    if args.imitation_rounds > 0:
        imitation = ImitationConfig(
            teacher="scripted-predictive",
            rounds=args.imitation_rounds,
            episodes=args.imitation_episodes,
        )
    method = "dagger" if imitation is not None else "ppo"
    if imitation is not None and args.timesteps > 0:
        method = "dagger-ppo"
    runs = [out / f"{method}-{mode}-s{seed}" for mode in MODES for seed in seeds]
    # predicted first: the slowest mode, and the one whose models are shipped
    train_modes = MODES if args.train_only is None else tuple(args.train_only.split(","))
    unknown = sorted(set(train_modes) - set(MODES))
    if unknown:
        raise SystemExit(f"--train-only: unknown mode(s) {unknown}; the modes are {MODES}")
    for mode in sorted(train_modes, key=lambda m: m != "predicted"):
        for seed in seeds:
            run = out / f"{method}-{mode}-s{seed}"
            if _trained(run, args.timesteps):
                print(f"{run}: trained already")
                continue
            cfg = TrainConfig(
                algo="ppo",
                obs_mode=mode,
                timesteps=args.timesteps,
                n_envs=args.n_envs,
                seed=seed,
                out=str(run),
                eval_every=0,
                checkpoint_every=10_000,
                progress=False,
                imitation=imitation,
                hyperparameters=(("policy_kwargs", {"net_arch": list(NET)}),),
            )
            t0 = time.perf_counter()
            doc = train(cfg, resume=(run / "config.json").exists() and imitation is None)
            print(
                f"{run}: {doc.get('imitation', {}).get('steps', 0)} imitation steps, "
                f"{doc['trained_timesteps']} PPO steps in {time.perf_counter() - t0:.0f} s",
                flush=True,
            )
    if args.train_only is not None:
        return
    training = {}
    for r in runs:
        d = json.loads((r / "config.json").read_text())
        training[str(r)] = {
            "obs_mode": d["obs_mode"],
            "seed": d["seed"],
            "imitation_steps": d.get("imitation", {}).get("steps", 0),
            "trained_timesteps": d["trained_timesteps"],
            "wall_seconds": d["wall_seconds"],
        }
    names = [*SCRIPTED, *(str(r) for r in runs)]
    envs = ["Roundabout-v0", *[e for e in args.transfer.split(",") if e]]
    docs = {}
    for env_id in envs:
        specs = {n: agent_spec(n, env_id=env_id) for n in names}
        count = args.episodes if env_id == "Roundabout-v0" else args.transfer_episodes
        eval_seeds = list(range(count))
        results = {}
        for name, spec in specs.items():
            t0 = time.perf_counter()
            results[name] = evaluate(spec, eval_seeds, workers=args.workers)
            print(
                f"{env_id}: evaluated {name} ({spec.obs_mode}) in {time.perf_counter() - t0:.0f} s",
                flush=True,
            )
        doc = report(results, specs)
        doc["training"] = training
        doc["env_id"] = env_id
        docs[env_id] = doc
        tag = env_id.removesuffix("-v0")
        write_json(doc, out / f"results-{tag}.json")
        plot(doc, out / f"results-{tag}.png")
    write_report(out, docs)


def mode_pairs(doc: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Paired differences between the modes: each mode's runs against the other's.

    Run k of one mode is paired with run k of the other (same training seed) on every
    evaluation seed, so three runs each on 200 seeds are 600 pairs.
    """
    by_mode: dict[str, list[str]] = {}
    for name, d in doc["agents"].items():
        if Path(name).name.startswith(("dagger", "ppo")):
            by_mode.setdefault(d["obs_mode"], []).append(name)
    eps = {
        name: [EpisodeResult(**{**e, "route": tuple(e["route"])}) for e in doc["episodes"][name]]
        for names in by_mode.values()
        for name in names
    }
    out = {}
    for a, b in (("truth", "predicted"), ("measured", "predicted"), ("truth", "measured")):
        ra, rb = sorted(by_mode.get(a, [])), sorted(by_mode.get(b, []))
        n = min(len(ra), len(rb))
        if n == 0:
            continue
        base = [r for name in ra[:n] for r in eps[name]]
        other = [r for name in rb[:n] for r in eps[name]]
        out[f"{b} - {a} ({n} runs each)"] = paired_difference(base, other)
    return out


def write_report(out: Path, docs: dict[str, dict[str, Any]]) -> None:
    """results.md from the evaluation documents (one per env), and print it."""
    md_all = ""
    training: dict[str, Any] = {}
    for env_id, doc in docs.items():
        training = doc.get("training", training)
        pairs = {"paired": mode_pairs(doc)}
        md_all += f"\n### {env_id}\n\n" + table(doc) + _paired_rows(doc)
        md_all += _paired_rows(pairs).replace(
            "against the first agent (same seeds",
            "between the modes (same training and evaluation seeds",
        )
    train_rows = "\n".join(
        f"| {r} | {t['obs_mode']} | {t['imitation_steps']} | {t['trained_timesteps']} | "
        f"{t['wall_seconds'] / 60:.1f} |"
        for r, t in training.items()
    )
    md_all += (
        "\nTraining (this machine): imitation steps are the DAgger episodes' decision steps,"
        " PPO steps those of reinforcement learning after them.\n\n"
        "| run | obs | imitation steps | PPO steps | minutes |\n|---|---|---|---|---|\n"
        + train_rows
        + "\n"
    )
    (out / "results.md").write_text(md_all)
    print(md_all)
    print(f"-> {out}/results.md, results-*.json, results-*.png")


if __name__ == "__main__":
    main()
