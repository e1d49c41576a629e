"""Benchmark: the stack's commands on the demo's 600 s recording against ``record`` itself.

Runs, side by side in one run and each as a user would (a fresh ``roundabout`` process,
wall time including start-up, reading and writing the CSV files): ``record`` of 600 s of
the paper scenario (seed 1, as ``scripts/demo.sh``), ``noisify`` with the paper's noise,
then the commands that run the prediction stack over the noisy file: ``estimate --map``,
``segment --causal --online``, ``segment`` (smoothed, offline) and ``forecast``
(``--horizon 3 --every 1``). Prints each one's time and its ratio to ``record``'s. The
issue's target: ``forecast`` and ``segment --causal --online`` each at most 4x ``record``.

Each command runs once before timing, so numba's compile cache is warm (a user's
first run on a new machine also compiles the kernels, see ``scripts/bench_stack.py``).

Usage::

    python scripts/bench_cli.py [--seconds 600] [--repeat 3]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from roundabout_env.scenarios import get_scenario


def roundabout() -> list[str]:
    """The command line to run ``roundabout`` with this interpreter."""
    exe = Path(sys.executable).with_name("roundabout")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("roundabout")
    if found is None:
        raise SystemExit("the roundabout command is not installed (pip install -e .)")
    return [found]


def timed(args: list[str], repeat: int) -> float:
    """Median wall time of ``repeat`` runs of a command, s."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(args, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cmd = roundabout()
    net = get_scenario("paper").net_file
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        tracks, noisy = str(d / "tracks.csv"), str(d / "noisy.csv")
        rec = [*cmd, "record", "--scenario", "paper", "--seconds", f"{args.seconds:g}",
               "--seed", "1", "--out", tracks]  # fmt: skip
        subprocess.run(rec, check=True, capture_output=True)
        noise = [*cmd, "noisify", tracks, "--xy-std", "0.5", "--heading-std", "0.5", "--seed",
                 "1", "--out", noisy]  # fmt: skip
        subprocess.run(noise, check=True, capture_output=True)
        jobs = {
            "record": rec,
            "estimate --map": [*cmd, "estimate", noisy, "--map", str(net), "--out",
                               str(d / "est.csv")],
            "segment --causal --online": [*cmd, "segment", noisy, "--map", str(net), "--causal",
                                          "--online", "--out", str(d / "seg.csv")],
            "segment (smoothed)": [*cmd, "segment", noisy, "--map", str(net), "--out",
                                   str(d / "seg2.csv")],
            "forecast": [*cmd, "forecast", noisy, "--map", str(net), "--horizon", "3",
                         "--every", "1", "--out", str(d / "fc.csv")],
        }  # fmt: skip
        for job in jobs.values():  # warm numba's cache and the file system
            subprocess.run(job, check=True, capture_output=True)
        spent = {name: timed(job, args.repeat) for name, job in jobs.items()}
    base = spent["record"]
    print(f"{args.seconds:g} s of the paper scenario, median of {args.repeat} runs each:")
    print(f"{'command':28s} {'wall s':>8s} {'x record':>9s}")
    for name, sec in spent.items():
        print(f"{name:28s} {sec:8.2f} {sec / base:9.2f}")
    for name in ("forecast", "segment --causal --online"):
        ratio = spent[name] / base
        print(f"{name}: {ratio:.2f}x record (target <= 4x: {'MET' if ratio <= 4 else 'NOT MET'})")


if __name__ == "__main__":
    main()
