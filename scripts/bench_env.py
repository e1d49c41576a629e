"""Benchmark: decision steps per second of the environment in each observation mode.

Side by side in one run: raw SUMO steps per second through the adapter, then, for
``Roundabout-v0`` (paper scenario, medium traffic) and ``RoundaboutDense-v0`` (dense), the
decision steps per second (0.5 s, 5 SUMO steps each) in ``truth``, ``measured`` and
``predicted`` modes, with random actions (resets not timed), and, if ``highway-env`` is
installed, its ``roundabout-v1`` as the peer a user would otherwise pick. HighwayEnv's step
is ``1 / policy_frequency`` s of simulated time (1 s by default) and ours 0.5 s, so the two
are compared in simulated seconds per second of computing. The targets: ``predicted`` costs at most
3x ``truth`` per decision step on both ids, and simulates at least 2x as many seconds per
wall second as HighwayEnv.

It also splits a ``predicted`` decision step of ``Roundabout-v0`` into its parts (SUMO,
tracker, CHAMP, forecast, the rest), each timed around the component's own call: the
tracker and CHAMP run at the 10 Hz sensor rate, five times per decision. The modes and the
peer take turns in rounds (each env made, warmed up, timed and closed in turn: libsumo runs
one simulation per process), and each figure is the median over the rounds, so a slow
spell of a shared machine does not fall on one mode only. Steps are timed in the calling
thread's CPU time (SUMO runs in-process through libsumo, so a step is single-threaded
work; time the machine gives to other programs is left out), and the cost ratio is the
median of the rounds' ratios.

Then the clients' cases (``--clients``, or ``--only-clients`` for these alone):

- **A second env in one process.** libsumo holds one simulation per process, so a second
  env there runs libsumo in a helper process (backend ``process``); for reference, also an
  env over traci. Each is timed in wall-clock seconds (its SUMO runs in another process)
  per decision step (resets not included) and per reset, in the same rounds as the first
  env on libsumo. Target: the second env's decision step within 2x the first's.
- **Evaluation on Ray.** ``evaluate_on_ray`` of the scripted predictive agent on the same
  seeds with 1 and then 2 actors on a local Ray of 2 CPUs: episodes per wall second,
  actors' start-up included. Target: at least 1.7x with 2 actors on 2 cores.

Usage::

    python scripts/bench_env.py [--steps 600] [--rounds 5] [--clients | --only-clients]
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import numpy as np

import roundabout_env  # noqa: F401  (registers the ids)
from predictor.champ import BatchChamp
from predictor.forecast import Forecaster
from predictor.tracker import Tracker
from roundabout_env.scenarios import get_scenario
from roundabout_env.sumo_adapter import SumoConfig, SumoSimulation

PARTS: list[tuple[str, type, str]] = [
    ("SUMO", SumoSimulation, "step"),
    ("tracker", Tracker, "step"),
    ("CHAMP", BatchChamp, "update"),
    ("forecast", Forecaster, "forecast"),
]


@contextmanager
def timed_parts() -> Iterator[dict[str, float]]:
    """Accumulate the seconds spent in each of PARTS' methods while the block runs."""
    spent: dict[str, float] = defaultdict(float)
    saved = []
    for name, cls, meth in PARTS:
        orig = getattr(cls, meth)

        def wrapper(*a: Any, _o: Callable[..., Any] = orig, _n: str = name, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return _o(*a, **k)
            finally:
                spent[_n] += time.perf_counter() - t0

        setattr(cls, meth, wrapper)
        saved.append((cls, meth, orig))
    try:
        yield spent
    finally:
        for cls, meth, orig in saved:
            setattr(cls, meth, orig)


def decision_rate(env: gym.Env, steps: int, seed: int = 0, warmup: int = 20) -> float:  # type: ignore[type-arg]
    """Decision steps per second over ``steps`` timed steps (resets not timed).

    ``warmup`` untimed steps first, so numba's kernels are loaded (or compiled, on a
    first run: ``scripts/bench_stack.py`` reports that time) before the clock runs.
    """
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for _ in range(warmup):
        _, _, term, trunc, _ = env.step(2)
        if term or trunc:
            env.reset()
    elapsed, done = 0.0, 0
    while done < steps:
        action = env.action_space.sample() if rng.random() < 0.5 else 2
        t0 = time.thread_time()
        _, _, term, trunc, _ = env.step(action)
        elapsed += time.thread_time() - t0
        done += 1
        if term or trunc:
            env.reset()
    return done / elapsed


def wall_rates(env: gym.Env, steps: int, seed: int) -> tuple[float, float]:  # type: ignore[type-arg]
    """(Decision steps per wall second, resets not included; mean reset wall seconds)."""
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    env.reset(seed=seed)
    resets, reset_s, elapsed = 1, time.perf_counter() - t0, 0.0
    for k in range(steps):
        action = env.action_space.sample() if rng.random() < 0.5 else 2
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(action)
        elapsed += time.perf_counter() - t0
        if (term or trunc) and k < steps - 1:
            t0 = time.perf_counter()
            env.reset()
            reset_s += time.perf_counter() - t0
            resets += 1
    return steps / elapsed, reset_s / resets


def bench_second_env(steps: int, rounds: int) -> None:
    """The first env on libsumo, a second in this process, and one over traci."""
    mode = "predicted"
    first = gym.make("Roundabout-v0", obs_mode=mode)
    second = gym.make("Roundabout-v0", obs_mode=mode)
    over_traci = gym.make("Roundabout-v0", obs_mode=mode, backend="traci")
    envs = {"first env (libsumo)": first, "second env (helper process)": second,
            "an env over traci": over_traci}  # fmt: skip
    for env in envs.values():
        env.reset(seed=0)
        for _ in range(20):
            env.step(2)
    kinds = {name: type(env.unwrapped._sim).__name__ for name, env in envs.items()}
    rate: dict[str, list[float]] = defaultdict(list)
    reset: dict[str, list[float]] = defaultdict(list)
    per_round = max(1, steps // rounds)
    for r in range(rounds):
        for name, env in envs.items():
            steps_s, reset_s = wall_rates(env, per_round if "traci" not in name else
                                          max(1, per_round // 4), seed=r)  # fmt: skip
            rate[name].append(steps_s)
            reset[name].append(reset_s)
    for env in envs.values():
        env.close()
    print(f"Roundabout-v0 {mode}, decision steps per wall second and reset time, median of "
          f"{rounds} rounds:")  # fmt: skip
    for name in envs:
        print(f"  {name:28s} {np.median(rate[name]):7.1f} steps/s  "
              f"reset {1e3 * np.median(reset[name]):6.0f} ms  ({kinds[name]})")  # fmt: skip
    base = rate["first env (libsumo)"]
    for name in ("second env (helper process)", "an env over traci"):
        cost = float(np.median([b / o for b, o in zip(base, rate[name], strict=True)]))
        target = " (target <= 2x: " + ("MET)" if cost <= 2.0 else "NOT MET)") if (
            "helper" in name) else ""  # fmt: skip
        print(f"  {name} costs {cost:.2f}x the first env's decision step{target}")


def bench_ray(seeds: int) -> None:
    """evaluate_on_ray with 1 and 2 actors on a local Ray of 2 CPUs."""
    from agents.evaluate import agent_spec
    from agents.on_ray import connected, evaluate_on_ray

    spec = agent_spec("scripted-predictive")
    with connected(None, 2, RuntimeError):
        evaluate_on_ray(spec, [0], workers=1)  # Ray's own first start-up, untimed
        per_s = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            results = evaluate_on_ray(spec, list(range(seeds)), workers=workers)
            per_s[workers] = len(results) / (time.perf_counter() - t0)
    ratio = per_s[2] / per_s[1]
    print(
        f"evaluate --ray, scripted-predictive on Roundabout-v0, {seeds} seeds, actors' "
        "start-up included:"
    )
    for workers, v in per_s.items():
        print(f"  {workers} actor{'s' if workers > 1 else ''}: {v:5.2f} episodes/s")
    verdict = "MET" if ratio >= 1.7 else "NOT MET"
    print(f"  2 actors run {ratio:.2f}x the episodes per second of 1 (target >= 1.7x: {verdict})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=600, help="timed steps per mode in all")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--clients", action="store_true", help="also the clients' cases")
    ap.add_argument("--only-clients", action="store_true", help="only the clients' cases")
    ap.add_argument(
        "--ray-seeds", type=int, default=100, help="episodes per Ray run (default 100, as evaluate)"
    )
    args = ap.parse_args()
    if args.only_clients:
        bench_second_env(args.steps, args.rounds)
        bench_ray(args.ray_seeds)
        return
    sc = get_scenario("paper")
    sim = SumoSimulation(SumoConfig(sc.net_file, (sc.routes("medium"),)))
    sim.start(seed=1)
    for _ in range(600):
        sim.step()
    t0 = time.perf_counter()
    for _ in range(3000):
        sim.step()
    raw = 3000 / (time.perf_counter() - t0)
    sim.close()
    print(f"raw SUMO (adapter, subscriptions): {raw:9.0f} steps/s")
    # rounds: every mode (and the peer) once per round, so a slow spell of this shared
    # machine hits them alike; each figure is the median over the rounds
    jobs = [(env_id, mode) for env_id in ("Roundabout-v0", "RoundaboutDense-v0")
            for mode in ("truth", "measured", "predicted")]  # fmt: skip
    have_hw = importlib.util.find_spec("highway_env") is not None
    if have_hw:
        import highway_env  # noqa: F401

        jobs.append(("roundabout-v1", "highway-env"))
    per_round = max(1, args.steps // args.rounds)
    samples: dict[tuple[str, str], list[float]] = defaultdict(list)
    seconds_per_step: dict[tuple[str, str], float] = {}
    for r in range(args.rounds):
        for job in jobs:
            env_id, mode = job
            env = gym.make(env_id) if mode == "highway-env" else gym.make(env_id, obs_mode=mode)
            cfg = env.unwrapped.config
            seconds_per_step[job] = (
                1.0 / float(cfg["policy_frequency"]) if mode == "highway-env"
                else cfg.decision_period
            )  # fmt: skip
            samples[job].append(decision_rate(env, per_round, seed=r))
            env.close()
    rate = {job: float(np.median(v)) for job, v in samples.items()}
    print(f"decision steps per CPU second, median of {args.rounds} rounds of {per_round} steps:")
    for job in jobs:
        sim = rate[job] * seconds_per_step[job]
        step_s = seconds_per_step[job]
        print(f"{job[0]:19s} {job[1]:11s} {rate[job]:9.1f} steps/s "
              f"({sim:7.1f} simulated s per CPU s, {step_s:g} s a step)")  # fmt: skip
    for env_id in ("Roundabout-v0", "RoundaboutDense-v0"):
        ratios = [t / p for t, p in zip(samples[(env_id, "truth")],
                                        samples[(env_id, "predicted")], strict=True)]  # fmt: skip
        ratio = float(np.median(ratios))
        verdict = "MET" if ratio <= 3.0 else "NOT MET"
        print(f"{env_id}: predicted costs {ratio:.2f}x truth per decision step (per round "
              f"{min(ratios):.2f}-{max(ratios):.2f}; target <= 3x: {verdict})")  # fmt: skip
        if have_hw:
            hw = ("roundabout-v1", "highway-env")
            ours = rate[(env_id, "predicted")] * seconds_per_step[(env_id, "predicted")]
            ratio = ours / (rate[hw] * seconds_per_step[hw])
            verdict = "MET" if ratio >= 2.0 else "NOT MET"
            print(f"{env_id} predicted simulates {ratio:.2f}x HighwayEnv roundabout-v1's "
                  f"simulated seconds per CPU second (target >= 2x: {verdict})")  # fmt: skip
    if not have_hw:
        print("HighwayEnv roundabout-v1: not installed (pip install highway-env to compare)")
    env = gym.make("Roundabout-v0", obs_mode="predicted")
    with timed_parts() as spent:
        t0 = time.perf_counter()
        decision_rate(env, args.steps)
        total = time.perf_counter() - t0
    env.close()
    steps = args.steps
    print("predicted decision step, by part (ms per decision step, resets included):")
    for name, _, _ in PARTS:
        print(f"  {name:9s} {1e3 * spent[name] / steps:7.2f}")
    print(f"  {'rest':9s} {1e3 * (total - sum(spent.values())) / steps:7.2f}")
    print(f"  {'total':9s} {1e3 * total / steps:7.2f}")
    if args.clients:
        bench_second_env(args.steps, args.rounds)
        bench_ray(args.ray_seeds)


if __name__ == "__main__":
    main()
