"""Benchmark: microseconds per vehicle per UKF predict+update, filterpy vs the batched UKF.

Measures, in one run and on the same simulated measurements (CTRV vehicles, some
turning, dt = 0.1 s, paper eq. 14 measurement noise), at N = 1, 10, 50, 200 vehicles:

- ``filterpy``: one ``filterpy.kalman.UnscentedKalmanFilter`` per vehicle, with
  ``MerweScaledSigmaPoints`` and the heading-aware mean / residual / add functions of
  ``tests/test_ukf.py``, stepped by a Python loop over the vehicles (``Q`` is set per
  filter from its own heading; the headings are turned into Q matrices by one batched
  ``process_covariance`` call per step, which favours filterpy slightly);
- ``BatchUKF``: one :class:`predictor.ukf.BatchUKF` holding all N vehicles, one
  ``process_covariance``, one ``predict`` and one ``update`` call per step;
- ``Tracker.step``: the project's full :class:`predictor.tracker.Tracker` with the
  default ``FilterParams()`` (an IMM of several CTRV UKF modes, so several UKFs per
  vehicle, plus the mode mixing and the bookkeeping), for information.

Then the tracker alone, per vehicle per frame, at the same N, without a map (the
vehicles above) and with the paper scenario's map (each vehicle drives along a lane of
it, so the map aid's lane lookup, gates and guards all work as on a recording; two
filter banks per vehicle): the per-frame kernels are compiled by numba, and their
first-call compile time is measured in a fresh process with an empty numba cache
(``NUMBA_CACHE_DIR`` pointed at a new temporary folder).

Each figure is the best of ``--repeats`` timed runs of at least ``--min-time`` seconds
(fewer steps for large N with filterpy), each on freshly initialised filters after a
few warm-up steps; ``time.perf_counter`` wall time divided by steps and by N. The
issue's target is printed at the end: the batched UKF at N = 50 at least 25x faster per
vehicle than filterpy. Total run time is about a minute. Usage::

    python scripts/bench_ukf.py [--sizes 1 10 50 200] [--min-time 0.5] [--repeats 3]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
from numpy.typing import NDArray

from predictor.ctrv import ctrv_transition, process_covariance
from predictor.roadmap import RoadMap, load_sumo_net
from predictor.tracker import FilterParams, Tracker
from predictor.tracks import wrap_angle
from predictor.ukf import BatchUKF, MerweSigmaPoints
from roundabout_env.scenarios import get_scenario

FloatArray = NDArray[np.float64]

DT = 0.1
ALPHA, BETA, KAPPA = 0.5, 2.0, -2.0  # the tracker's defaults
ACCEL_STD, YAW_ACCEL_STD = 1.0, 0.8
R = np.diag([0.25, 0.25, 0.25])
P0 = np.diag([0.5, 0.5, 0.1, 2.0, 0.05])
WARMUP_STEPS = 8  # > FilterParams.init_samples, so Tracker births are over
TARGET_N, TARGET_RATIO = 50, 25.0

# A ``setup_*(n, steps, seed)`` builds fresh filters and measurements and runs the
# warm-up (untimed); it returns a Runner that performs ``steps`` steps (timed).
Runner = Callable[[], None]


# ---------------------------------------------------------------------- scenario
def scenario(n: int, steps: int, seed: int) -> tuple[FloatArray, FloatArray]:
    """Initial estimates (n, 5) and measurements (steps, n, 3) of n CTRV vehicles."""
    rng = np.random.default_rng(seed)
    truth = np.column_stack(
        [
            rng.uniform(-50, 50, n),
            rng.uniform(-50, 50, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(3, 15, n),
            np.where(rng.random(n) < 0.3, 0.0, rng.uniform(-0.5, 0.5, n)),
        ]
    )
    x0 = truth + rng.normal(0.0, [0.5, 0.5, 0.2, 1.0, 0.1], truth.shape)
    x0[:, 2] = wrap_angle(x0[:, 2])
    z = np.empty((steps, n, 3))
    for k in range(steps):
        truth = ctrv_transition(truth, DT)
        z[k] = truth[:, :3] + rng.normal(0.0, 0.5, (n, 3))
    z[..., 2] = wrap_angle(z[..., 2])
    return x0, z


# ---------------------------------------------------------------------- filterpy
def _circular_mean(sigmas: FloatArray, wm: FloatArray) -> FloatArray:
    mean: FloatArray = np.dot(wm, sigmas)
    mean[2] = np.arctan2(np.dot(wm, np.sin(sigmas[:, 2])), np.dot(wm, np.cos(sigmas[:, 2])))
    return mean


def _residual(a: FloatArray, b: FloatArray) -> FloatArray:
    d = np.asarray(a, dtype=np.float64) - b
    d[2] = wrap_angle(d[2])
    return d


def _state_add(a: FloatArray, b: FloatArray) -> FloatArray:
    s = np.asarray(a, dtype=np.float64) + b
    s[2] = wrap_angle(s[2])
    return s


def _hx_single(s: FloatArray) -> FloatArray:
    out: FloatArray = s[:3].copy()
    return out


def _hx_batch(s: FloatArray) -> FloatArray:
    out: FloatArray = s[..., :3].copy()
    return out


def filterpy_filters(x0: FloatArray) -> list[UnscentedKalmanFilter]:
    filters = []
    for x in x0:
        f = UnscentedKalmanFilter(
            dim_x=5,
            dim_z=3,
            dt=DT,
            hx=_hx_single,
            fx=ctrv_transition,
            points=MerweScaledSigmaPoints(5, ALPHA, BETA, KAPPA, subtract=_residual),
            x_mean_fn=_circular_mean,
            z_mean_fn=_circular_mean,
            residual_x=_residual,
            residual_z=_residual,
            state_add=_state_add,
        )
        f.x = x.copy()
        f.P = P0.copy()
        f.R = R.copy()
        filters.append(f)
    return filters


def filterpy_step(filters: list[UnscentedKalmanFilter], z: FloatArray) -> None:
    q = process_covariance(np.array([f.x[2] for f in filters]), DT, ACCEL_STD, YAW_ACCEL_STD)
    for i, f in enumerate(filters):
        f.Q = q[i]
        f.predict()
        f.update(z[i])


def setup_filterpy(n: int, steps: int, seed: int) -> Runner:
    x0, z = scenario(n, WARMUP_STEPS + steps, seed)
    filters = filterpy_filters(x0)
    for k in range(WARMUP_STEPS):
        filterpy_step(filters, z[k])

    def run() -> None:
        for k in range(WARMUP_STEPS, WARMUP_STEPS + steps):
            filterpy_step(filters, z[k])

    return run


# ---------------------------------------------------------------------- BatchUKF
def batch_ukf() -> BatchUKF:
    points = MerweSigmaPoints(5, ALPHA, BETA, KAPPA)
    return BatchUKF(points, ctrv_transition, _hx_batch, x_angles=(2,), z_angles=(2,))


def batch_step(
    ukf: BatchUKF, x: FloatArray, p: FloatArray, z: FloatArray
) -> tuple[FloatArray, FloatArray]:
    q = process_covariance(x[:, 2], DT, ACCEL_STD, YAW_ACCEL_STD)
    x, p = ukf.predict(x, p, DT, q)
    x, p, _, _ = ukf.update(x, p, z, R)
    return x, p


def setup_batch(n: int, steps: int, seed: int) -> Runner:
    x0, z = scenario(n, WARMUP_STEPS + steps, seed)
    ukf = batch_ukf()
    x, p = x0.copy(), np.tile(P0, (n, 1, 1))
    for k in range(WARMUP_STEPS):
        x, p = batch_step(ukf, x, p, z[k])

    def run() -> None:
        xs, ps = x, p
        for k in range(WARMUP_STEPS, WARMUP_STEPS + steps):
            xs, ps = batch_step(ukf, xs, ps, z[k])

    return run


# ---------------------------------------------------------------------- Tracker
def setup_tracker(n: int, steps: int, seed: int, road: RoadMap | None = None) -> Runner:
    """A runner of ``steps`` tracker steps of ``n`` cars (on the map's lanes if ``road``)."""
    if road is None:
        _, z = scenario(n, WARMUP_STEPS + steps, seed)
    else:
        z = lane_scenario(road, n, WARMUP_STEPS + steps, seed)
    tracker = Tracker(DT, FilterParams(), road=road)
    ids = [f"veh{i}" for i in range(n)]
    for k in range(WARMUP_STEPS):
        tracker.step(k * DT, ids, z[k])
    assert len(tracker.track_ids) == n

    def run() -> None:
        for k in range(WARMUP_STEPS, WARMUP_STEPS + steps):
            tracker.step(k * DT, ids, z[k])

    return run


def lane_scenario(road: RoadMap, n: int, steps: int, seed: int) -> FloatArray:
    """Measurements (steps, n, 3) of n vehicles each driving along a lane of ``road``.

    Each vehicle starts at a random point of a random lane (of at least 20 m) and drives
    along its centreline at 5-12 m/s, back to the lane's start at its end; measured with
    the paper's noise (std 0.5 m, 0.5 rad).
    """
    rng = np.random.default_rng(seed)
    lanes = [lane.shape for lane in road.lanes.values()]
    lanes = [s for s in lanes if np.sum(np.hypot(*np.diff(s, axis=0).T)) >= 20.0]
    z = np.empty((steps, n, 3))
    for i in range(n):
        shape = lanes[rng.integers(len(lanes))]
        seg = np.diff(shape, axis=0)
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
        s = (rng.uniform(0.0, cum[-1]) + rng.uniform(5.0, 12.0) * DT * np.arange(steps)) % cum[-1]
        k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
        frac = (s - cum[k]) / np.maximum(cum[k + 1] - cum[k], 1e-9)
        z[:, i, :2] = shape[k] + frac[:, None] * seg[k]
        z[:, i, 2] = np.arctan2(seg[k, 1], seg[k, 0])
    z += rng.normal(0.0, 0.5, z.shape)
    z[..., 2] = wrap_angle(z[..., 2])
    return z


def paper_road() -> RoadMap:
    """The paper scenario's road map."""
    return load_sumo_net(get_scenario("paper").net_file)


def setup_tracker_map(n: int, steps: int, seed: int) -> Runner:
    return setup_tracker(n, steps, seed, paper_road())


def compile_time() -> float:
    """Seconds of the tracker's first steps (with a map) in a fresh process, empty numba cache.

    That is the numba compile time of the kernels plus a few milliseconds of work.
    """
    code = (
        "import time; t0 = time.perf_counter(); import numpy as np; "
        "from predictor.tracker import Tracker; import scripts.bench_ukf as b; "
        "road = b.paper_road(); z = b.lane_scenario(road, 2, 10, 0); "
        "t0 = time.perf_counter(); tr = Tracker(b.DT, road=road)\n"
        "for k in range(10): tr.step(k * b.DT, ['a', 'b'], z[k])\n"
        "print(time.perf_counter() - t0)"
    )
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run(
            [sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True,
            check=True,
        )  # fmt: skip
    return float(out.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------------- timing
def measure(
    setup: Callable[[int, int, int], Runner], n: int, min_time: float, repeats: int, seed: int
) -> tuple[float, int]:
    """Best microseconds per vehicle per step over ``repeats`` runs, and the step count."""
    probe_steps = 3
    run = setup(n, probe_steps, seed)
    t0 = time.perf_counter()
    run()
    per_step = (time.perf_counter() - t0) / probe_steps
    steps = max(probe_steps, math.ceil(min_time / max(per_step, 1e-9)))
    best = math.inf
    for r in range(repeats):
        run = setup(n, steps, seed + r)
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best / steps / n * 1e6, steps


def agreement(n: int = 10, steps: int = 50, seed: int = 99) -> float:
    """Largest difference of x and P between filterpy and BatchUKF on one run."""
    x0, z = scenario(n, steps, seed)
    filters = filterpy_filters(x0)
    ukf = batch_ukf()
    x, p = x0.copy(), np.tile(P0, (n, 1, 1))
    for k in range(steps):
        filterpy_step(filters, z[k])
        x, p = batch_step(ukf, x, p, z[k])
    fx = np.array([f.x for f in filters])
    fp = np.array([f.P for f in filters])
    dx = fx - x
    dx[:, 2] = wrap_angle(dx[:, 2])
    return float(max(np.abs(dx).max(), np.abs(fp - p).max()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 10, 50, 200])
    ap.add_argument("--min-time", type=float, default=0.5, help="s per timed run")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs, best is kept")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    modes = len(FilterParams().modes)
    kind = f"IMM of {modes} CTRV UKF modes" if modes > 1 else "one CTRV UKF"
    print(
        f"CTRV UKF (n=5, m=3), dt={DT} s, alpha={ALPHA} beta={BETA} kappa={KAPPA}; "
        f"best of {args.repeats} runs of >= {args.min_time} s each"
    )
    print(
        f"filterpy vs BatchUKF on the same data: max |diff| of x, P after 50 steps = "
        f"{agreement():.1e}"
    )
    print(f"Tracker.step uses the default FilterParams(): {kind} per vehicle (for information)")
    print()
    head = (
        f"{'N':>5} | {'filterpy':>12} | {'BatchUKF':>12} | {'filterpy/':>10} | {'Tracker.step':>14}"
    )
    sub = (
        f"{'':>5} | {'us/veh/step':>12} | {'us/veh/step':>12} | {'batched':>10} | "
        f"{f'us/veh ({modes} modes)':>14}"
    )
    print(head)
    print(sub)
    print("-" * len(sub))
    t_start = time.perf_counter()
    ratios: dict[int, float] = {}
    for n in args.sizes:
        t_fp, s_fp = measure(setup_filterpy, n, args.min_time, args.repeats, args.seed)
        t_b, s_b = measure(setup_batch, n, args.min_time, args.repeats, args.seed)
        t_tr, s_tr = measure(setup_tracker, n, args.min_time, args.repeats, args.seed)
        ratios[n] = t_fp / t_b
        print(
            f"{n:>5} | {t_fp:>12.1f} | {t_b:>12.1f} | {ratios[n]:>9.1f}x | {t_tr:>14.1f}"
            f"   (steps timed: {s_fp}, {s_b}, {s_tr})",
            flush=True,
        )
    print()
    print("Tracker.step alone, us per vehicle per frame (total us per frame in brackets):")
    print(f"{'N':>5} | {'no map':>20} | {'paper map':>20}")
    for n in args.sizes:
        t_plain, _ = measure(setup_tracker, n, args.min_time, args.repeats, args.seed)
        t_map, _ = measure(setup_tracker_map, n, args.min_time, args.repeats, args.seed)
        print(
            f"{n:>5} | {t_plain:>8.1f} ({t_plain * n:>8.0f}) | {t_map:>8.1f} ({t_map * n:>8.0f})",
            flush=True,
        )
    print(f"numba compile time of the tracker kernels (fresh process, empty cache): "
          f"{compile_time():.1f} s")  # fmt: skip
    print(f"\ntotal benchmark time {time.perf_counter() - t_start:.0f} s")
    if TARGET_N in ratios:
        met = ratios[TARGET_N] >= TARGET_RATIO
        verdict = "MET" if met else "NOT MET"
        print(
            f"target: BatchUKF at N = {TARGET_N} at least {TARGET_RATIO:g}x faster per vehicle "
            f"than filterpy -> {verdict} ({ratios[TARGET_N]:.1f}x)"
        )
    else:
        print(f"target not evaluated: N = {TARGET_N} not in --sizes")


if __name__ == "__main__":
    main()
