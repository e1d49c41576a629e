"""Fit one policy to the DAgger labels of several runs, and choose its fit by held-out runs.

Each run of ``roundabout train --imitate`` keeps its labels (``RUN/imitation.npz``): the
observations its student and teacher drove through, each with the teacher's action. A run's
own fit sees only its own labels; pooled, the labels of several training seeds are several
times as many states. Runs in different envs with one observation layout pool too (the
shipped ``pretrained/dagger-predicted-mixed`` pools runs in ``Roundabout-v0`` and
``RoundaboutDense-v0``); the pooled run's ``env_id`` is the first run's and
``imitation.envs`` lists them all. This script

1. with ``--search``, scores fits (network sizes x minibatch updates) by how often they give
   the teacher's action on the labels of a run left out of the fit, each run left out in
   turn (the labels come from training seeds only, so nothing here touches an evaluation
   seed);
2. fits a fresh policy of the chosen (or given) size to the labels of all the runs and writes
   it as a run directory (``model.zip`` and ``config.json``, the first run's settings with
   the pooling recorded), which ``roundabout evaluate --agent OUT`` loads.

Usage::

    python scripts/fit_imitation.py RUN [RUN ...] --out OUT [--net 128,128] [--updates 6000]
        [--search] [--grid "64,64:3000;128,128:8000"] [--search-out FILE.json]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.evaluate import EvaluationError, write_json
from agents.imitation import ImitationConfig, fit
from agents.train import CONFIG, IMITATION_DATA, MODEL, _save_model, load_run_config

#: The fits the search tries: (network, minibatch updates).
GRID = (((64, 64), 3000), ((128, 128), 3000), ((128, 128), 8000), ((256, 256), 8000))


class _Spaces(gym.Env[Any, Any]):
    """An env that only has the run's spaces (the model is built without SUMO)."""

    def __init__(self, observation_space: Any, action_space: Any) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
        return self.observation_space.sample(), {}

    def step(self, action: Any) -> Any:
        return self.observation_space.sample(), 0.0, True, False, {}


def _load(run: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    path = run / IMITATION_DATA
    if not path.is_file():
        raise SystemExit(f"{path}: no DAgger labels here (a run of roundabout train --imitate)")
    try:
        d = np.load(path)
        return d["obs"], d["actions"], d["returns"]
    except (OSError, KeyError, ValueError) as exc:
        raise SystemExit(f"{path}: no DAgger labels here ({exc})") from None


#: The spaces of the runs' models (set in main from the first run's model).
SPACES: list[Any] = []
#: The first run's PPO settings but its network (set in main from its config), so that the
#: pooled model goes on with them under ``--init-from`` (rollouts of its n_steps, its
#: entropy coefficient) and its config.json says what the model holds.
SETTINGS: dict[str, Any] = {}


def _model(net: tuple[int, ...], seed: int) -> Any:
    from stable_baselines3 import PPO

    env = _Spaces(*SPACES)
    return PPO("MlpPolicy", env, seed=seed, verbose=0, **SETTINGS,
               policy_kwargs={"net_arch": list(net)})  # fmt: skip


def _fit(data: list[tuple[np.ndarray, np.ndarray, np.ndarray]], net: tuple[int, ...],
         updates: int, seed: int) -> tuple[Any, dict[str, float]]:  # fmt: skip
    obs = np.concatenate([d[0] for d in data])
    act = np.concatenate([d[1] for d in data])
    ret = np.concatenate([d[2] for d in data])
    model = _model(net, seed)
    cfg = ImitationConfig(updates=updates)
    out = fit(model, list(obs), act, ret, cfg, np.random.default_rng(seed))
    return model, out


def search(
    runs: list[Path], data: list[Any], out: Path | None, grid: Any = GRID
) -> tuple[tuple[int, ...], int]:
    """Leave-one-run-out label accuracy of each fit in ``grid``; the best (net, updates)."""
    rows = []
    for net, updates in grid:
        accs = []
        t0 = time.perf_counter()
        for k in range(len(data)):
            rest = [d for i, d in enumerate(data) if i != k]
            model, _ = _fit(rest, net, updates, seed=0)
            pred, _ = model.predict(data[k][0], deterministic=True)
            accs.append(float(np.mean(pred == data[k][1])))
        rows.append({
            "net": list(net), "updates": updates, "held_out_accuracy": accs,
            "mean": float(np.mean(accs)), "seconds": time.perf_counter() - t0,
        })  # fmt: skip
        print(f"net {net} updates {updates}: held-out accuracy {np.mean(accs):.3f} "
              f"({', '.join(f'{a:.3f}' for a in accs)})", flush=True)  # fmt: skip
    best = max(rows, key=lambda r: r["mean"])
    if out is not None:
        write_json({"runs": [str(r) for r in runs], "grid": rows, "chosen": best}, out)
    return tuple(best["net"]), int(best["updates"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="runs of roundabout train --imitate")
    ap.add_argument("--out", type=Path, required=True, help="the pooled run's directory")
    ap.add_argument("--net", default="128,128", help="layer sizes (default 128,128)")
    ap.add_argument("--updates", type=int, default=6000, help="minibatch updates (default 6000)")
    ap.add_argument("--search", action="store_true", help="choose net and updates (GRID)")
    ap.add_argument("--search-out", type=Path, default=None)
    ap.add_argument("--grid", default=None, help="the search's fits, 'NET:UPDATES;...'")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    try:
        net = tuple(int(x) for x in args.net.split(","))
    except ValueError:
        raise SystemExit(f"--net wants layer sizes like 256,256, got {args.net!r}") from None
    try:
        docs = [load_run_config(r) for r in args.runs]
    except EvaluationError as exc:
        raise SystemExit(str(exc)) from None
    modes = {d["obs_mode"] for d in docs}
    if len(modes) != 1:
        raise SystemExit(f"the runs are of several observation modes {sorted(modes)}: pool one")
    if (args.out / CONFIG).exists():
        raise SystemExit(f"{args.out} already holds a run; give another --out")
    data = [_load(r) for r in args.runs]
    # runs of several envs (e.g. Roundabout-v0 and RoundaboutDense-v0) pool when their
    # observations have one layout; labels of another width would be another policy's input
    widths = {r: d[0].shape[1:] for r, d in zip(args.runs, data, strict=True)}
    if len(set(widths.values())) != 1:
        raise SystemExit(
            "the runs' observations differ in shape, so their labels do not pool: "
            + ", ".join(f"{r}: {w}" for r, w in widths.items())
        )
    from stable_baselines3 import PPO

    first = PPO.load(str(args.runs[0] / MODEL), device="cpu")
    if not isinstance(first.action_space, spaces.Discrete):
        raise SystemExit(f"{args.runs[0]}: not a discrete-action run")
    SPACES[:] = [first.observation_space, first.action_space]
    SETTINGS.clear()
    SETTINGS.update(
        {k: v for k, v in docs[0].get("hyperparameters", {}).items() if k != "policy_kwargs"}
    )
    updates = args.updates
    if args.search:
        if len(data) < 2:
            raise SystemExit("--search leaves one run out in turn: give at least two runs")
        grid = GRID
        if args.grid:
            try:
                grid = tuple(
                    (tuple(int(x) for x in n.split(",")), int(u))
                    for n, u in (item.split(":") for item in args.grid.split(";"))
                )
            except ValueError:
                raise SystemExit(f"--grid wants 'NET:UPDATES;...', got {args.grid!r}") from None
        net, updates = search(args.runs, data, args.search_out, grid)
    t0 = time.perf_counter()
    model, record = _fit(data, net, updates, args.seed)
    wall = time.perf_counter() - t0
    doc = dict(docs[0])
    doc["hyperparameters"] = {
        **doc.get("hyperparameters", {}),
        "policy_kwargs": {"net_arch": list(net)},
    }
    doc["seed"] = args.seed
    doc["trained_timesteps"] = 0
    doc["imitation"] = {
        **{k: v for k, v in doc.get("imitation", {}).items() if k != "rounds_record"},
        "updates": updates,
        "pooled_from": [str(r) for r in args.runs],
        "envs": sorted({d["env_id"] for d in docs}),
        "labels": int(sum(len(d[1]) for d in data)),
        "steps": int(sum(d.get("imitation", {}).get("steps", 0) for d in docs)),
        "fit_accuracy": record["accuracy"],
        "fit_seconds": wall,
    }
    doc["wall_seconds"] = float(sum(d.get("wall_seconds", 0.0) for d in docs)) + wall
    args.out.mkdir(parents=True, exist_ok=True)
    _save_model(model, args.out / MODEL)
    write_json(doc, args.out / CONFIG)
    print(
        f"pooled {len(data)} runs ({doc['imitation']['labels']} labels), net {net}, "
        f"{updates} updates: fit accuracy {record['accuracy']:.3f} in {wall:.0f} s -> {args.out}"
    )


if __name__ == "__main__":
    from agents.cli import run_script

    run_script(main, __file__)
