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
median of the rounds' ratios. Usage::

    python scripts/bench_env.py [--steps 600] [--rounds 5]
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=600, help="timed steps per mode in all")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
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


if __name__ == "__main__":
    main()
