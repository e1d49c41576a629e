"""Experiment: what is the prediction stack worth to an ego agent?

Trains PPO in each observation mode (``truth``, ``measured``, ``predicted``), several
training seeds each, then evaluates on the same evaluation seeds: the scripted gap
acceptance agent on the prediction stack (``scripted-predictive``), the same agent on
measurements with constant-velocity extrapolation (``scripted-cv``), the cautious
baseline and every PPO model. Writes the table as Markdown, the full results as JSON and
a bar chart. Runs that are already trained (a ``config.json`` with its timesteps done)
are reused, so a second call only evaluates. Usage::

    python scripts/experiment_prediction_value.py [--timesteps 40000] [--train-seeds 0,1]
        [--episodes 200] [--out runs/experiment]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from agents.evaluate import agent_spec, evaluate, plot, report, table, write_json
from agents.train import TrainConfig, train

MODES = ("truth", "measured", "predicted")
SCRIPTED = ("scripted-predictive", "scripted-cv", "cautious")


def _trained(run: Path, timesteps: int) -> bool:
    try:
        doc = json.loads((run / "config.json").read_text())
    except (OSError, ValueError):
        return False
    return int(doc.get("trained_timesteps", 0)) >= timesteps and (run / "model.zip").exists()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=40_000)
    ap.add_argument("--train-seeds", default="0,1")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/experiment")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = [int(s) for s in args.train_seeds.split(",")]
    runs: list[Path] = []
    for mode in MODES:
        for seed in seeds:
            run = out / f"ppo-{mode}-s{seed}"
            runs.append(run)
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
            )
            t0 = time.perf_counter()
            doc = train(cfg, resume=(run / "config.json").exists())
            print(
                f"{run}: {doc['trained_timesteps']} steps in {time.perf_counter() - t0:.0f} s",
                flush=True,
            )
    eval_seeds = list(range(args.episodes))
    names = [*SCRIPTED, *(str(r) for r in runs)]
    specs = {n: agent_spec(n) for n in names}
    results = {}
    for name, spec in specs.items():
        t0 = time.perf_counter()
        results[name] = evaluate(spec, eval_seeds, workers=args.workers)
        print(f"evaluated {name} ({spec.obs_mode}) in {time.perf_counter() - t0:.0f} s", flush=True)
    doc = report(results, specs)
    doc["training"] = {
        str(r): {
            k: json.loads((r / "config.json").read_text())[k]
            for k in ("obs_mode", "seed", "trained_timesteps", "wall_seconds")
        }
        for r in runs
    }
    md = table(doc)
    pairs = []
    for pair, d in doc.get("paired", {}).items():
        lo, hi = d["time_to_exit_difference_ci95"]
        clo, chi = d["collision_rate_difference_ci95"]
        pairs.append(
            f"| {pair} | {100 * d['collision_rate_difference']:+.1f} [{100 * clo:+.1f}, "
            f"{100 * chi:+.1f}] | {d['time_to_exit_difference']:+.2f} [{lo:+.2f}, {hi:+.2f}] "
            f"| {d['both_succeeded']} |"
        )
    md += (
        "\n\nPaired differences against the first agent (same seeds; 95% bootstrap CI):\n\n"
        "| pair | collision rate, pp | time to exit, s | seeds both finished |\n"
        "|---|---|---|---|\n" + "\n".join(pairs) + "\n"
    )
    train_rows = "\n".join(
        f"| {r} | {t['obs_mode']} | {t['trained_timesteps']} | {t['wall_seconds'] / 60:.1f} |"
        for r, t in doc["training"].items()
    )
    md += (
        "\nTraining (PPO, this machine):\n\n| run | obs | steps | minutes |\n|---|---|---|---|\n"
        + train_rows
        + "\n"
    )
    (out / "results.md").write_text(md)
    write_json(doc, out / "results.json")
    plot(doc, out / "results.png")
    print(md)
    print(f"-> {out}/results.md, results.json, results.png")


if __name__ == "__main__":
    main()
