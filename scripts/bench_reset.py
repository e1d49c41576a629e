"""Benchmark: what a ``reset()`` of ``RoundaboutRandom-v0`` costs beside a shipped scenario's.

Side by side in one run, every figure the median of ``--resets`` resets, wall-clock:

1. ``Roundabout-v0`` (the paper scenario): resets between episodes driven by the
   ``scripted-predictive`` agent (truncated at ``--steps`` decisions).
2. ``RoundaboutRandom-v0``, the same, with unseeded resets, as a training loop does: the
   roundabout each reset draws was built in the background during the episode before.
3. ``RoundaboutRandom-v0`` with a new seed every reset (as ``roundabout evaluate`` does)
   on an empty cache: each reset builds its roundabout first (netconvert and routes).
4. The same seeds again: every roundabout comes from the cache.
5. Generated roundabouts of the paper scenario's size and traffic (four arms at random
   angles, radius 25 m, 150 m arms, its speeds and truck share), cached: the generated
   roundabouts hold more cars on average (more and longer arms, bigger rings), and the
   warm-up's cost grows with the cars; this row has the same traffic as the first.

The ratios printed are each case's median over the shipped scenario's. Then, in a fresh
Python process with an empty cache, the first ``gym.make`` + ``reset()`` of each id (the
imports, building the first roundabout, starting SUMO, the warm-up): what a new user waits
for on a fresh machine. All runs use ``obs_mode`` ``--obs-mode`` (default truth). Usage::

    python scripts/bench_reset.py [--resets 20] [--steps 120] [--obs-mode truth]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

import gymnasium as gym

import roundabout_env  # noqa: F401  (registers the ids)
from agents.scripted import AGENTS


def reset_times(
    env_id: str, seeds: list[int | None], steps: int, obs_mode: str, **options: Any
) -> list[float]:
    """Wall seconds of each reset, with an episode of the scripted agent after each."""
    env = gym.make(env_id, obs_mode=obs_mode, **options)
    agent = AGENTS["scripted-predictive"].for_env(env)
    out = []
    try:
        env.reset(seed=12345)  # the first reset (SUMO's start-up) is not counted
        for seed in seeds:
            t0 = time.perf_counter()
            obs, info = env.reset(seed=seed)
            out.append(time.perf_counter() - t0)
            agent.reset()
            for _ in range(steps):
                obs, _, term, trunc, info = env.step(agent.act(obs, info))
                if term or trunc:
                    break
    finally:
        env.close()
    return out


FIRST = """
import time
t0 = time.perf_counter()
import gymnasium as gym
import roundabout_env
env = gym.make({env_id!r}, obs_mode={mode!r})
env.reset(seed=0)
print(time.perf_counter() - t0)
env.close()
"""


def first_reset(env_id: str, obs_mode: str) -> float:
    """Seconds from a fresh interpreter's first import to its first reset, empty cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "ROUNDABOUT_GYM_CACHE": cache}
        code = FIRST.format(env_id=env_id, mode=obs_mode)
        res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True)  # fmt: skip
        return float(res.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--resets", type=int, default=20)
    ap.add_argument("--steps", type=int, default=120, help="decisions per episode at most")
    ap.add_argument("--obs-mode", default="truth", choices=["truth", "measured", "predicted"])
    args = ap.parse_args(argv)
    n, steps, mode = args.resets, args.steps, args.obs_mode
    with tempfile.TemporaryDirectory() as cache:
        os.environ["ROUNDABOUT_GYM_CACHE"] = cache
        rows = {
            "Roundabout-v0 (paper), unseeded": reset_times(
                "Roundabout-v0", [None] * n, steps, mode
            ),
            "RoundaboutRandom-v0, unseeded (built ahead)": reset_times(
                "RoundaboutRandom-v0", [None] * n, steps, mode
            ),
            "RoundaboutRandom-v0, new seeds, empty cache": reset_times(
                "RoundaboutRandom-v0", list(range(1000, 1000 + n)), steps, mode
            ),
            "RoundaboutRandom-v0, the same seeds, cached": reset_times(
                "RoundaboutRandom-v0", list(range(1000, 1000 + n)), steps, mode
            ),
        }
        # the paper's geometry and traffic drawn as generated roundabouts (arms at random
        # angles): what is left of the difference once the traffic is the same
        paper_like = {"radius": 25.0, "arms": [4, 4], "two_lane_probability": 0.0,
                      "approach_length": 150.0, "arm_speed": 13.89,
                      "ring_lateral_accel": 8.33**2 / 25.0, "truck_share": 0.04,
                      "demand_scale": 1.0}  # fmt: skip
        seeds = list(range(2000, 2000 + n))
        reset_times("RoundaboutRandom-v0", seeds, 1, mode, random_roundabout=paper_like)
        rows["RoundaboutRandom-v0, paper-sized, cached"] = reset_times(
            "RoundaboutRandom-v0", seeds, steps, mode, random_roundabout=paper_like
        )
    base = statistics.median(next(iter(rows.values())))
    print(f"reset() wall time, median of {n} resets, obs_mode {mode}, episodes of <= {steps} "
          "decisions by scripted-predictive between them")  # fmt: skip
    print(f"{'case':48s} {'median ms':>10s} {'p90 ms':>8s} {'vs paper':>9s}")
    for name, times in rows.items():
        med = statistics.median(times)
        p90 = sorted(times)[int(0.9 * (len(times) - 1))]
        print(f"{name:48s} {1000 * med:10.0f} {1000 * p90:8.0f} {med / base:8.2f}x")
    print("first make + reset in a fresh process (imports, first build, SUMO start, warm-up):")
    for env_id in ("Roundabout-v0", "RoundaboutRandom-v0"):
        print(f"  {env_id:22s} {first_reset(env_id, mode):6.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
