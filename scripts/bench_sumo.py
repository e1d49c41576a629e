"""Benchmark: SUMO steps per second, reading states by subscriptions vs by polling.

Runs the paper scenario at medium density with the same seed, in one process, one
simulation after another (libsumo allows one at a time), for each backend (libsumo in
process, traci over a socket) and each way of reading:

- ``raw``: ``simulationStep`` only, nothing read (the floor);
- ``subscriptions``: the adapter's way, every vehicle's position, angle, speed and lane
  from one ``getAllSubscriptionResults`` call per step;
- ``polling``: one ``getPosition``/``getAngle``/``getSpeed``/``getLaneID``/``getLength``
  call per vehicle per step.

Each run first warms up (default 300 s of traffic) so the net holds its steady-state
number of vehicles, then times the next steps. Usage::

    python scripts/bench_sumo.py [--warmup 300] [--steps 3000] [--scenario paper]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from roundabout_env.scenarios import get_scenario
from roundabout_env.sumo_adapter import SumoConfig, SumoSimulation


def run(
    backend: str, mode: str, scenario: str, density: str, warmup: float, steps: int, seed: int
) -> tuple[float, float]:
    sc = get_scenario(scenario)
    sim = SumoSimulation(SumoConfig(sc.net_file, (sc.routes(density),), backend=backend))
    sim.start(seed=seed)
    try:
        read = {"raw": sim.step_raw, "subscriptions": sim.step, "polling": sim.step_raw}[mode]
        for _ in range(round(warmup / sim.config.step_length)):
            read()
        counts = []
        t0 = time.perf_counter()
        for _ in range(steps):
            read()
            if mode == "polling":
                counts.append(len(sim.states_by_polling().ids))
            elif mode == "subscriptions":
                counts.append(len(sim.states().ids))
        elapsed = time.perf_counter() - t0
    finally:
        sim.close()
    return steps / elapsed, float(np.mean(counts)) if counts else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--density", default="medium")
    ap.add_argument("--warmup", type=float, default=300.0, help="s of traffic before timing")
    ap.add_argument("--steps", type=int, default=3000, help="timed steps")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    print(
        f"scenario {args.scenario}, {args.density} density, "
        f"{args.steps} timed steps after {args.warmup:g} s"
    )
    print(f"{'backend':8s} {'mode':15s} {'steps/s':>10s} {'vehicles':>9s} {'vs polling':>11s}")
    for backend in ("libsumo", "traci"):
        results = {
            m: run(backend, m, args.scenario, args.density, args.warmup, args.steps, args.seed)
            for m in ("raw", "subscriptions", "polling")
        }
        for mode, (rate, veh) in results.items():
            ratio = rate / results["polling"][0]
            print(f"{backend:8s} {mode:15s} {rate:10.0f} {veh:9.1f} {ratio:10.2f}x")


if __name__ == "__main__":
    main()
