"""CHAMP change-point detection of each car's policy (paper eqs. 31-39, 44-46).

The online Viterbi recursion of Niekum et al. (CHAMP, 2014) after Fearnhead and Liu:
with ``j`` the last change point before ``t`` (the segment is ``j+1..t``) and ``pi`` its
policy,

    P_t(j, pi)  = (1 - G(t - j - 1)) L(j, t, pi) P(pi) P_j^MAP                    (eq. 38)
    P_t^MAP     = max_{j, pi} g(t - j) / (1 - G(t - j - 1)) P_t(j, pi)             (eq. 39)

where ``L`` is the policy evidence of the segment, the maximised likelihood of eqs. 44-45
with the BIC penalty of eq. 35 (``log L - k/2 log n``), and ``g``, ``G`` the density and
distribution of the segment length: a Gaussian truncated below at a minimum length (eqs.
32-33). Everything is in log space.

Units of the segment-length prior. The paper gives mean 50 and minimum 25 samples, at a
sampling rate it does not state; at 10 Hz that would forbid the merges, which last about
1.0-2.5 s (10-25 samples) on the shipped scenarios. Here the prior is set in seconds and
converted with the data's time step. Defaults: minimum 0.5 s (shorter than any merge),
and a broad Gaussian, mean 20 s and std 30 s, because one prior serves both policies and
lane-keep segments on an approach last 10-30 s: with mean 3 s and std 4 s the prior split
long approaches and moved merges earlier (clean-track merge F1 0.93 instead of 1.00 on
50 passages of the paper scenario, ``scripts/evaluate_champ.py``).

Cost per step is bounded: candidate change points ("particles") are pruned to those within
``prune_nats`` of the best and at most ``max_particles``, and each particle's policies
are simulated and scored incrementally (running residual sums), so a step costs
O(max_particles) whatever the track's length.

Implementation. :class:`BatchChamp` holds the particles of all cars in arrays (cars x
particles x policies: simulated state, path cursor, running sums, each policy's
reference path as points and arc lengths) and advances every car of a frame in one call
of a numba kernel, which also makes a new particle's two reference paths from the flat
lane tables of :class:`~predictor.policies.PolicyLibrary` (lanes matched by
:class:`~predictor.lanematch.LaneMatcher`). :class:`OnlineChamp` is a one-car view of it;
:func:`segment_track` runs that over a whole track and recovers the MAP change points and
segment policies by backtracking the Viterbi path. There is one implementation (no
Python fallback).

Why numba: the work is a closed-loop simulation per particle and policy (a short
nearest-segment search, a pure-pursuit target, seven libm calls) with data-dependent
branches (merge paths stop at their end, particles come and go), which does not
vectorise into numpy array operations without recomputing or masking most of it, but is
a tight scalar loop in compiled code. The kernel repeats the per-car Python code's float
operations in the same order (CPython's ``math.remainder`` and ``math.hypot``, numpy's
pairwise ``np.sum``, Python's ``min``/``max``), so the answers are the same bit for bit
(``tests/test_champ.py`` replays the stored reference of the old per-car code:
policies, posteriors and segments identical). ``scripts/bench_champ.py`` on the shared
2-core development machine (load 2-3; medians of 5 runs): cars circling the paper ring,
default parameters (27-30 particles), 9.4 / 10.1 / 11.1 us per car per frame at 10 / 50
/ 200 cars, lane matching included (the old pure-Python per-car ``OnlineChamp``: 0.8-1.0
ms per update on the same machine in the same session); 1.09x at 600 s versus 10 s of
track; the one-car ``OnlineChamp`` view costs about 30 us per update (per-call overhead);
the first call in a fresh process compiles for about 7 s, later processes load the
cached kernels in about 0.3 s.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from predictor._jit import njit
from predictor.lanematch import LaneMatcher
from predictor.policies import (
    CONNECTION,
    POLICY_K,
    POLICY_NAMES,
    RING,
    Path,
    PolicyError,
    PolicyLibrary,
    PolicyParams,
)
from predictor.roadmap import RoadMap
from predictor.validation import require_positive

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
NEG_INF = -math.inf


class SegmentationError(ValueError):
    """A track cannot be segmented (too short, bad values)."""


@dataclass(frozen=True)
class ChampParams:
    """Segment-length prior and pruning.

    Attributes:
        mean_length: Mean of the Gaussian segment-length prior, s.
        std_length: Its standard deviation, s.
        min_length: Truncation: no segment shorter than this, s.
        max_particles: Most candidate change points kept per step.
        prune_nats: Candidates more than this below the best (log) are dropped.
        policy_prior: Prior probability of each policy (same order as POLICY_NAMES).
        stop_speed: Samples slower than this (m/s) are left out of the recursion and
            belong to the segment of the moving sample before them. A standing car fits
            every policy equally, so without this a car waiting at the yield line got a
            merge segment covering its whole wait (measured on the paper scenario).
    """

    mean_length: float = 20.0
    std_length: float = 30.0
    min_length: float = 0.5
    max_particles: int = 30
    prune_nats: float = 30.0
    policy_prior: tuple[float, ...] = (0.5, 0.5)
    stop_speed: float = 0.3

    def __post_init__(self) -> None:
        require_positive(self, "mean_length", "std_length", "min_length", "prune_nats")
        if not (math.isfinite(self.stop_speed) and self.stop_speed >= 0):
            raise ValueError(f"ChampParams.stop_speed must be >= 0 m/s, got {self.stop_speed!r}")
        if not isinstance(self.max_particles, int) or self.max_particles < 2:
            raise ValueError(
                f"ChampParams.max_particles must be an int >= 2, got {self.max_particles!r}"
            )
        if len(self.policy_prior) != len(POLICY_NAMES) or abs(sum(self.policy_prior) - 1) > 1e-9:
            raise ValueError(
                f"ChampParams.policy_prior needs {len(POLICY_NAMES)} probabilities summing to 1"
            )


class LengthPrior:
    """Truncated-Gaussian segment-length prior in samples (eqs. 32-33).

    ``log_g(n)`` is the log probability that a segment has exactly ``n`` samples and
    ``log_survival(n)`` = log(1 - G(n)) that it has more than ``n``.
    """

    def __init__(self, params: ChampParams, dt: float) -> None:
        self._mu, self._sd = params.mean_length / dt, params.std_length / dt
        self.min_n = max(1, round(params.min_length / dt))
        lo = self.min_n - 0.5
        self._z = self._sf(lo)  # mass above the truncation
        self._lo = lo
        self._cache_g: dict[int, float] = {}
        self._cache_s: dict[int, float] = {}

    def _sf(self, n: float) -> float:
        """P(Gaussian length > n), without scipy's per-call overhead."""
        return 0.5 * math.erfc((n - self._mu) / (self._sd * math.sqrt(2.0)))

    def log_g(self, n: int) -> float:
        """Log P(length == n samples)."""
        if n < self.min_n:
            return NEG_INF
        got = self._cache_g.get(n)
        if got is None:
            p = (self._sf(max(n - 0.5, self._lo)) - self._sf(n + 0.5)) / self._z
            got = math.log(p) if p > 0 else -745.0
            self._cache_g[n] = got
        return got

    def log_survival(self, n: int) -> float:
        """Log P(length > n samples) = log(1 - G(n))."""
        if n < self.min_n:
            return 0.0
        got = self._cache_s.get(n)
        if got is None:
            p = self._sf(n + 0.5) / self._z
            got = math.log(p) if p > 0 else -745.0
            self._cache_s[n] = got
        return got


@dataclass(frozen=True)
class Segment:
    """One segment of a track: samples ``start..end`` (inclusive) under ``policy``."""

    start: int
    end: int
    policy: str


# ---------------------------------------------------------------------------- kernels
# Float arithmetic below is written operation for operation as the per-car reference
# (Python floats: math.remainder, math.hypot, min/max, numpy's pairwise np.sum), so the
# answers are the same bit for bit, not only close.

_SIM_X, _SIM_Y, _SIM_TH, _SIM_E2, _SIM_EN, _SIM_H2 = 0, 1, 2, 3, 4, 5
_ST_HAS, _ST_CURSOR, _ST_N, _ST_STOPPED, _ST_M, _ST_STOP_END = 0, 1, 2, 3, 4, 5
_LANE_KEEP, _MERGE = 0, 1
_ERR_PATH = 1  # a reference path with fewer than two distinct points


@njit
def _pymin(a: float, b: float) -> float:
    """Python's ``min(a, b)`` on floats (``a`` unless ``b < a``)."""
    return b if b < a else a


@njit
def _pymax(a: float, b: float) -> float:
    """Python's ``max(a, b)`` on floats (``a`` unless ``b > a``)."""
    return b if b > a else a


@njit
def _wrap(angle: float) -> float:
    """Wrap to (-pi, pi]: ``math.remainder(angle, 2 pi)`` as CPython computes it."""
    absx = abs(angle)
    if absx < math.pi:  # the remainder is the angle itself (exactly: 2 pi - |x| > |x|)
        return angle
    y = 2.0 * math.pi
    m = np.fmod(absx, y)
    c = y - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:
        r = m - 2.0 * np.fmod(0.5 * (absx - m), y)
    out = math.copysign(1.0, angle) * r
    return math.pi if out == -math.pi else out


@njit
def _two_product(x: float, y: float) -> tuple[float, float]:
    """``x * y`` and its exact rounding error (Dekker's split)."""
    z = x * y
    t = x * 134217729.0
    xh = t - (t - x)
    xl = x - xh
    t = y * 134217729.0
    yh = t - (t - y)
    yl = y - yh
    return z, ((xh * yh - z) + xh * yl + xl * yh) + xl * yl


@njit
def _py_hypot(x: float, y: float) -> float:
    """``math.hypot(x, y)`` as CPython 3.10+ computes it (its ``vector_norm``)."""
    ax, ay = abs(x), abs(y)
    mx = ay if ay > ax else ax
    if math.isinf(mx):
        return mx
    if math.isnan(ax) or math.isnan(ay):
        return math.nan
    if mx == 0.0:
        return mx
    factor = 1.0
    _, e = math.frexp(mx)
    if e < -1023:  # subnormal: CPython scales by DBL_MIN and recurses once
        factor = 2.2250738585072014e-308
        ax, ay, mx = ax / factor, ay / factor, mx / factor
        _, e = math.frexp(mx)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (ax, ay):
        hi, lo = _two_product(v * scale, v * scale)
        total = csum + hi
        frac2 += (csum - total) + hi
        csum = total
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_product(-h, h)
    total = csum + hi
    frac2 += (csum - total) + hi
    csum = total
    frac1 += lo
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return factor * (h / scale)


@njit
def _np_block_sum(a: FloatArray, lo: int, n: int) -> float:
    """Numpy's pairwise-summation leaf: ``n <= 128`` values, eight accumulators."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return float(res)


@njit
def _np_sum(a: FloatArray, lo: int, n: int) -> float:
    """``np.sum(a[lo : lo + n])`` as numpy computes it (pairwise, float64).

    numpy halves blocks longer than 128 (the first half a multiple of 8) and adds the
    halves' sums; done here with an explicit stack (numba's cache cannot hold a
    recursive function safely).
    """
    task_lo = np.empty(64, dtype=np.int64)
    task_n = np.empty(64, dtype=np.int64)  # -1: add the two sums on top of the stack
    vals = np.empty(64)
    nt, nv = 1, 0
    task_lo[0], task_n[0] = lo, n
    while nt:
        nt -= 1
        tl, tn = task_lo[nt], task_n[nt]
        if tn < 0:
            nv -= 1
            vals[nv - 1] = vals[nv - 1] + vals[nv]
        elif tn <= 128:
            vals[nv] = _np_block_sum(a, tl, tn)
            nv += 1
        else:
            n2 = tn // 2
            n2 -= n2 % 8
            task_lo[nt], task_n[nt] = 0, -1
            task_lo[nt + 1], task_n[nt + 1] = tl + n2, tn - n2
            task_lo[nt + 2], task_n[nt + 2] = tl, n2
            nt += 3
    return float(vals[0])


@njit
def _lane_point(
    pool_xy: FloatArray, pool_cum: FloatArray, pool_seg: FloatArray, p0: int, npt: int, s: float
) -> tuple[float, float, int]:
    """Point at arc ``s`` of a lane and the index of its segment (``_lane_from``)."""
    count = 0  # np.searchsorted(cum, s, side="right")
    while count < npt and pool_cum[p0 + count] <= s:
        count += 1
    i = min(max(count - 1, 0), npt - 2)
    f = (s - pool_cum[p0 + i]) / _pymax(pool_seg[p0 + i], 1e-12)
    g = _pymin(_pymax(f, 0.0), 1.0)
    ax, ay = pool_xy[p0 + i, 0], pool_xy[p0 + i, 1]
    bx, by = pool_xy[p0 + i + 1, 0], pool_xy[p0 + i + 1, 1]
    return ax + g * (bx - ax), ay + g * (by - ay), i


@njit
def _push(
    px: FloatArray,
    py: FloatArray,
    ps: FloatArray,
    c: int,
    j: int,
    pol: int,
    m: int,
    x: float,
    y: float,
    rx: float,
    ry: float,
) -> int:
    """Append raw point ``(x, y)`` after raw point ``(rx, ry)`` (``Path.from_points``).

    A point within 1e-6 m of the raw point before it is dropped; arc lengths are summed
    over the kept points. Returns the new number of kept points.
    """
    if m == 0:
        px[c, j, pol, 0], py[c, j, pol, 0], ps[c, j, pol, 0] = x, y, 0.0
        return 1
    if not (math.hypot(x - rx, y - ry) > 1e-6):
        return m
    ps[c, j, pol, m] = ps[c, j, pol, m - 1] + math.hypot(
        x - px[c, j, pol, m - 1], y - py[c, j, pol, m - 1]
    )
    px[c, j, pol, m], py[c, j, pol, m] = x, y
    return m + 1


@njit
def _push_lane(
    px: FloatArray,
    py: FloatArray,
    ps: FloatArray,
    c: int,
    j: int,
    pol: int,
    m: int,
    pool_xy: FloatArray,
    pool_seg: FloatArray,
    k0: int,
    k1: int,
    rx: float,
    ry: float,
) -> tuple[int, float, float]:
    """Append pool points ``k0..k1-1`` (one lane's) after raw point ``(rx, ry)``.

    As :func:`_push` point by point, but the distance from a point to the raw point
    before it is the lane's stored segment length (the same ``np.hypot`` of the same
    difference) for all points but the first, and it is also the arc step when that raw
    point was kept. Returns the new number of kept points and the last raw point.
    """
    kept = True
    for k in range(k0, k1):
        x, y = pool_xy[k, 0], pool_xy[k, 1]
        d = pool_seg[k - 1] if k > k0 else math.hypot(x - rx, y - ry)
        if not (d > 1e-6):
            kept = False
            continue
        if not (kept and k > k0):
            d = math.hypot(x - px[c, j, pol, m - 1], y - py[c, j, pol, m - 1])
        ps[c, j, pol, m] = ps[c, j, pol, m - 1] + d
        px[c, j, pol, m], py[c, j, pol, m] = x, y
        m += 1
        kept = True
    if k1 > k0:
        rx, ry = pool_xy[k1 - 1, 0], pool_xy[k1 - 1, 1]
    return m, rx, ry


@njit
def _push_fixed(
    px: FloatArray,
    py: FloatArray,
    ps: FloatArray,
    c: int,
    j: int,
    pol: int,
    fix_xy: FloatArray,
    f0: int,
    fn: int,
) -> int:
    """Make the path of a fixed polyline; returns its number of kept points."""
    m = _push(px, py, ps, c, j, pol, 0, fix_xy[f0, 0], fix_xy[f0, 1], 0.0, 0.0)
    for k in range(f0 + 1, f0 + fn):
        m = _push(
            px, py, ps, c, j, pol, m, fix_xy[k, 0], fix_xy[k, 1], fix_xy[k - 1, 0], fix_xy[k - 1, 1]
        )
    return m


@njit
def _build_paths(
    lane: int,
    s: float,
    horizon: float,
    merge_reach: float,
    kind: IntArray,
    approach: IntArray,
    length: FloatArray,
    pt0: IntArray,
    npt: IntArray,
    pool_xy: FloatArray,
    pool_cum: FloatArray,
    pool_seg: FloatArray,
    ring_next: IntArray,
    conn_next: IntArray,
    exit_fix: IntArray,
    entry_fix: IntArray,
    fix0: IntArray,
    fixn: IntArray,
    fix_xy: FloatArray,
    px: FloatArray,
    py: FloatArray,
    ps: FloatArray,
    c: int,
    j: int,
    scratch: FloatArray,
) -> tuple[int, int, int]:
    """Both reference paths of a car matched at arc ``s`` (m) of ``lane``.

    Writes lane keep into ``px[c, j, 0], py[c, j, 0], ps[c, j, 0]`` and merge into
    ``[c, j, 1]`` ((C, P, 2, M) arrays: points, m, and arc lengths, m), the paths the
    per-car ``PolicyLibrary.paths`` made. Returns the
    number of points of each (0: no such path) and whether merge stops at its end (1).
    """
    p0, n0 = pt0[lane], npt[lane]
    lk, mg, stop = 0, 0, 0
    if kind[lane] == CONNECTION:
        ax, ay, i = _lane_point(pool_xy, pool_cum, pool_seg, p0, n0, _pymin(s, length[lane] - 0.5))
        rx, ry = ax, ay
        mg = _push(px, py, ps, c, j, 1, 0, ax, ay, 0.0, 0.0)
        k0, k1 = p0 + i + 1, p0 + n0
        mg, rx, ry = _push_lane(px, py, ps, c, j, 1, mg, pool_xy, pool_seg, k0, k1, rx, ry)
        cur, guard = lane, 0
        while conn_next[cur] >= 0 and guard < 64:
            guard += 1
            cur = conn_next[cur]
            k0, k1 = pt0[cur] + 1, pt0[cur] + npt[cur]
            mg, rx, ry = _push_lane(px, py, ps, c, j, 1, mg, pool_xy, pool_seg, k0, k1, rx, ry)
        stop = 1
        k = p0 + i + 1
        theta = math.atan2(pool_xy[k, 1] - ay, pool_xy[k, 0] - ax)
        ex, ey = ax + horizon * math.cos(theta), ay + horizon * math.sin(theta)
        lk = _push(px, py, ps, c, j, 0, 0, ax, ay, 0.0, 0.0)
        lk = _push(px, py, ps, c, j, 0, lk, ex, ey, ax, ay)
        return lk, mg, stop
    ax, ay, i = _lane_point(pool_xy, pool_cum, pool_seg, p0, n0, s)
    lk = _push(px, py, ps, c, j, 0, 0, ax, ay, 0.0, 0.0)
    k0, k1 = p0 + i + 1, p0 + n0
    lk, rx, ry = _push_lane(px, py, ps, c, j, 0, lk, pool_xy, pool_seg, k0, k1, ax, ay)
    if kind[lane] == RING:
        # length of the lane from s (np.sum of the rest's segment lengths, pairwise)
        k = p0 + i + 1
        scratch[0] = math.hypot(pool_xy[k, 0] - ax, pool_xy[k, 1] - ay)
        count = 1
        for k in range(p0 + i + 1, p0 + n0 - 1):
            scratch[count] = pool_seg[k]
            count += 1
        total = _np_sum(scratch, 0, count)
        cur, guard, exit_path = lane, 0, -1
        while total < horizon and guard < 64:
            guard += 1
            nxt = ring_next[cur]
            if exit_path < 0 and total <= merge_reach:
                exit_path = exit_fix[cur]
            if nxt < 0:
                break
            k0, k1 = pt0[nxt] + 1, pt0[nxt] + npt[nxt]
            lk, rx, ry = _push_lane(px, py, ps, c, j, 0, lk, pool_xy, pool_seg, k0, k1, rx, ry)
            total += length[nxt]
            cur = nxt
        if exit_path >= 0:
            mg = _push_fixed(px, py, ps, c, j, 1, fix_xy, fix0[exit_path], fixn[exit_path])
            stop = 1
        return lk, mg, stop
    # approach, exit, other: along the lane, then straight on
    lx, ly = pool_xy[p0 + n0 - 1, 0], pool_xy[p0 + n0 - 1, 1]
    if i + 1 < n0 - 1:
        bx, by = pool_xy[p0 + n0 - 2, 0], pool_xy[p0 + n0 - 2, 1]
    else:
        bx, by = ax, ay
    theta = math.atan2(ly - by, lx - bx)
    ex, ey = lx + horizon * math.cos(theta), ly + horizon * math.sin(theta)
    lk = _push(px, py, ps, c, j, 0, lk, ex, ey, lx, ly)
    f = entry_fix[lane]
    if approach[lane] and length[lane] - s <= merge_reach and f >= 0:
        mg = _push_fixed(px, py, ps, c, j, 1, fix_xy, fix0[f], fixn[f])
        stop = 1
    return lk, mg, stop


@njit
def _pursuit(
    sim: FloatArray,
    st: IntArray,
    px: FloatArray,
    py: FloatArray,
    ps: FloatArray,
    c: int,
    j: int,
    pol: int,
    speed: float,
    ctrl: FloatArray,
) -> tuple[bool, float, float, float]:
    """First half of a policy's closed-loop step: foot point and pure-pursuit target.

    Moves the path cursor to the foot point of the simulated car (searched in a window
    of 6 segments from the cursor) and stops a merge at its path's end. The step itself
    (CTRV at the commanded yaw rate) is done by the kernel for all policies of a car at
    once, so the libm calls of different particles overlap.

    Args:
        sim: (C, P, 2, 6) x m, y m, theta rad and the residual sums of each car's
            particles' policies.
        st: (C, P, 2, 6) flags and counters (has, cursor, n, stopped, points, stop at end);
            ``[c, j, pol]`` is updated in place.
        px: (C, P, 2, M) x of the reference paths' points, m.
        py: (C, P, 2, M) their y, m.
        ps: (C, P, 2, M) arc length at each point, m.
        c: Car slot.
        j: Particle slot.
        pol: Policy index.
        speed: m/s.
        ctrl: (4,) lookahead time s, lookahead min m, lookahead max m, max yaw rate rad/s.

    Returns:
        Whether the simulated car moves, the target's offset from it (m, m) and the
        lookahead (m).
    """
    x, y = sim[c, j, pol, _SIM_X], sim[c, j, pol, _SIM_Y]
    m = st[c, j, pol, _ST_M]
    path_len = ps[c, j, pol, m - 1]
    last = m - 2
    i0 = min(st[c, j, pol, _ST_CURSOR], last)
    best_d, s_here, best_i = np.inf, 0.0, i0
    for i in range(i0, min(i0 + 6, last + 1)):
        ax, ay = px[c, j, pol, i], py[c, j, pol, i]
        dx, dy = px[c, j, pol, i + 1] - ax, py[c, j, pol, i + 1] - ay
        l2 = dx * dx + dy * dy
        t = ((x - ax) * dx + (y - ay) * dy) / l2 if l2 > 1e-12 else 0.0
        t = _pymin(_pymax(t, 0.0), 1.0)
        fx, fy = ax + t * dx - x, ay + t * dy - y
        d = fx * fx + fy * fy
        if d < best_d:
            best_d, s_here, best_i = d, ps[c, j, pol, i] + t * math.sqrt(l2), i
    st[c, j, pol, _ST_CURSOR] = best_i
    stop_end = st[c, j, pol, _ST_STOP_END] != 0
    if stop_end and s_here >= path_len - 1e-6:
        st[c, j, pol, _ST_STOPPED] = 1
    if st[c, j, pol, _ST_STOPPED]:
        return False, 0.0, 0.0, 0.0
    look = _pymin(_pymax(speed * ctrl[0], ctrl[1]), ctrl[2])
    if stop_end and s_here + look > path_len:
        # aim along the end tangent so the car does not cut the last metres
        extra = s_here + look - path_len
        ax, ay = px[c, j, pol, m - 2], py[c, j, pol, m - 2]
        bx, by = px[c, j, pol, m - 1], py[c, j, pol, m - 1]
        norm = _pymax(_py_hypot(bx - ax, by - ay), 1e-12)
        tx, ty = bx + extra * (bx - ax) / norm, by + extra * (by - ay) / norm
    else:
        sq = _pymin(_pymax(s_here + look, 0.0), path_len)
        i = best_i  # bisect_right(s, sq) - 1, as sq >= s_here >= s[best_i]
        while i + 1 < m and ps[c, j, pol, i + 1] <= sq:
            i += 1
        i = min(max(i, 0), m - 2)
        f = (sq - ps[c, j, pol, i]) / _pymax(ps[c, j, pol, i + 1] - ps[c, j, pol, i], 1e-12)
        ax, ay = px[c, j, pol, i], py[c, j, pol, i]
        tx = ax + f * (px[c, j, pol, i + 1] - ax)
        ty = ay + f * (py[c, j, pol, i + 1] - ay)
    return True, ty - y, tx - x, look


@njit
def _log_likelihood(sim: FloatArray, c: int, j: int, pol: int, n: int, noise: FloatArray) -> float:
    """Max log p(o | policy, offset) of a policy's samples so far (eqs. 44-45).

    ``noise`` is (3,): x/y residual variance m^2, heading variance rad^2, and the
    per-sample normaliser log(2 pi var_xy) + 0.5 log(2 pi var_h).
    """
    if n == 0:
        return 0.0
    offset = sim[c, j, pol, _SIM_EN] / n
    sse = _pymax(sim[c, j, pol, _SIM_E2] - n * offset * offset, 0.0)
    return float(-0.5 * sse / noise[0] - 0.5 * sim[c, j, pol, _SIM_H2] / noise[1] - n * noise[2])


@njit
def _current(value: FloatArray, order: IntArray, c: int, npart: int) -> tuple[int, float]:
    """Policy of the most probable current segment and its posterior probability.

    Args:
        value: (C, P, 2) log P_t(j, pi) of each car's particle slots.
        order: (C, P) each car's particle slots in list order.
        c: The car's slot.
        npart: Its particles kept (the first ``npart`` of ``order[c]``).
    """
    tot = np.empty(2)
    for pol in range(2):
        m = -np.inf
        for k in range(npart):
            m = _pymax(m, value[c, order[c, k], pol])
        if m > -np.inf:
            acc = 0.0
            for k in range(npart):
                acc += math.exp(value[c, order[c, k], pol] - m)
            tot[pol] = m + math.log(acc)
        else:
            tot[pol] = -np.inf
    top = _pymax(tot[0], tot[1])
    norm = 0.0
    for pol in range(2):
        if tot[pol] > -np.inf:
            norm += math.exp(tot[pol] - top)
    return (1 if tot[1] > tot[0] else 0), 1.0 / norm


@njit
def _reset_kernel(
    slots: IntArray, t: IntArray, nsamp: IntArray, npart: IntArray, last_map: FloatArray
) -> None:
    """Start empty tracks in ``slots``."""
    for c in slots:
        t[c], nsamp[c], npart[c], last_map[c] = -1, 0, 0, 0.0


@njit
def _update_kernel(
    slots: IntArray,
    xy: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    lane: IntArray,
    along: FloatArray,
    dt: float,
    stop_speed: float,
    prune_nats: float,
    max_particles: int,
    log_ppi: FloatArray,
    half_k: FloatArray,
    log_g: FloatArray,
    log_surv: FloatArray,
    log_n: FloatArray,
    ctrl: FloatArray,
    noise: FloatArray,
    geo: FloatArray,
    kind: IntArray,
    approach: IntArray,
    length: FloatArray,
    pt0: IntArray,
    npt: IntArray,
    pool_xy: FloatArray,
    pool_cum: FloatArray,
    pool_seg: FloatArray,
    ring_next: IntArray,
    conn_next: IntArray,
    exit_fix: IntArray,
    entry_fix: IntArray,
    fix0: IntArray,
    fixn: IntArray,
    fix_xy: FloatArray,
    t_of: IntArray,
    nsamp: IntArray,
    npart: IntArray,
    last_map: FloatArray,
    order: IntArray,
    start: IntArray,
    prev_map: FloatArray,
    value: FloatArray,
    sim: FloatArray,
    st: IntArray,
    path_x: FloatArray,
    path_y: FloatArray,
    path_s: FloatArray,
    back_start: IntArray,
    back_pol: IntArray,
    first_sample: IntArray,
    scratch: FloatArray,
    used: IntArray,
    score: FloatArray,
    sims: IntArray,
    work: FloatArray,
    out_policy: IntArray,
    out_p: FloatArray,
) -> int:
    """One observation for each car in ``slots``: the online Viterbi step (eqs. 38-39).

    Per car: a new particle (candidate change point) at this step with both policies'
    reference paths, every particle's policies advanced and scored, P^MAP and its
    argmax stored for backtracking, pruning, and the current policy written to
    ``out_policy``/``out_p``. Standing samples (speed < stop_speed) only join the step
    before them. Returns 0, or an error code.
    """
    for r in range(slots.shape[0]):
        c = slots[r]
        ox, oy, h, v = xy[r, 0], xy[r, 1], heading[r], speed[r]
        if v < stop_speed and t_of[c] >= 0:
            nsamp[c] += 1
            out_policy[r], out_p[r] = _current(value, order, c, npart[c])
            continue
        t_of[c] += 1
        tt = t_of[c]
        first_sample[c, tt] = nsamp[c]
        nsamp[c] += 1
        pm = last_map[c] if tt > 0 else 0.0
        # a new segment may start here: the free particle slot gets both paths
        used[:] = 0
        for k in range(npart[c]):
            used[order[c, k]] = 1
        j = 0
        while used[j]:
            j += 1
        lk, mg, stop = _build_paths(
            lane[r], along[r], geo[0], geo[1], kind, approach, length, pt0, npt, pool_xy,
            pool_cum, pool_seg, ring_next, conn_next, exit_fix, entry_fix, fix0, fixn,
            fix_xy, path_x, path_y, path_s, c, j, scratch,
        )  # fmt: skip
        if lk == 1 or mg == 1:
            return _ERR_PATH
        for pol in range(2):
            m = lk if pol == _LANE_KEEP else mg
            st[c, j, pol, _ST_HAS] = 1 if m > 0 else 0
            st[c, j, pol, _ST_CURSOR] = 0
            st[c, j, pol, _ST_N] = 0
            st[c, j, pol, _ST_STOPPED] = 0
            st[c, j, pol, _ST_M] = m
            st[c, j, pol, _ST_STOP_END] = stop if pol == _MERGE else 0
            sim[c, j, pol, _SIM_X] = ox
            sim[c, j, pol, _SIM_Y] = oy
            sim[c, j, pol, _SIM_TH] = h
            sim[c, j, pol, _SIM_E2] = 0.0
            sim[c, j, pol, _SIM_EN] = 0.0
            sim[c, j, pol, _SIM_H2] = 0.0
        start[c, j] = tt
        prev_map[c, j] = pm
        order[c, npart[c]] = j
        npart[c] += 1
        # every kept policy of every particle, in list order
        ns = 0
        for k in range(npart[c]):
            q = order[c, k]
            for pol in range(2):
                if st[c, q, pol, _ST_HAS] == 0:
                    value[c, q, pol] = -np.inf
                else:
                    sims[ns, 0], sims[ns, 1], sims[ns, 2] = q, pol, k
                    ns += 1
        # the closed-loop step (CTRV under pure pursuit), in phases over all of them so
        # that independent libm calls overlap: targets, commanded yaw rate, step
        for u in range(ns):
            q, pol = sims[u, 0], sims[u, 1]
            moving = False
            if st[c, q, pol, _ST_N] > 0:
                moving, dy, dx, look = _pursuit(sim, st, path_x, path_y, path_s, c, q, pol, v,
                                                ctrl)  # fmt: skip
            work[u, 0] = 1.0 if moving else 0.0
            if moving:
                alpha = math.atan2(dy, dx) - sim[c, q, pol, _SIM_TH]
                omega = 2.0 * v * math.sin(alpha) / look
                work[u, 1] = _pymin(_pymax(omega, -ctrl[3]), ctrl[3])
        for u in range(ns):
            if work[u, 0] != 0.0:
                half = 0.5 * work[u, 1] * dt
                work[u, 2] = half
                work[u, 3] = v * dt * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
        for u in range(ns):
            if work[u, 0] != 0.0:
                q, pol = sims[u, 0], sims[u, 1]
                theta, half, dist = sim[c, q, pol, _SIM_TH], work[u, 2], work[u, 3]
                sim[c, q, pol, _SIM_X] += dist * math.cos(theta + half)
                sim[c, q, pol, _SIM_Y] += dist * math.sin(theta + half)
                sim[c, q, pol, _SIM_TH] = _wrap(theta + work[u, 1] * dt)
        # residuals of this observation (eqs. 44-45), evidence and the recursion
        best_map, best_start, best_pol = -np.inf, tt, 0
        for u in range(ns):
            q, pol = sims[u, 0], sims[u, 1]
            theta = sim[c, q, pol, _SIM_TH]
            ex, ey = ox - sim[c, q, pol, _SIM_X], oy - sim[c, q, pol, _SIM_Y]
            nx, ny = -math.sin(theta), math.cos(theta)
            st[c, q, pol, _ST_N] += 1
            sim[c, q, pol, _SIM_E2] += ex * ex + ey * ey
            sim[c, q, pol, _SIM_EN] += ex * nx + ey * ny
            eh = _wrap(h - theta)
            sim[c, q, pol, _SIM_H2] += eh * eh
            n = tt - start[c, q] + 1
            nq = st[c, q, pol, _ST_N]
            evidence = _log_likelihood(sim, c, q, pol, nq, noise) - half_k[pol] * log_n[n]
            base = evidence + log_ppi[pol] + prev_map[c, q]
            value[c, q, pol] = log_surv[n - 1] + base
            cand = log_g[n] + base
            if cand > best_map:
                best_map, best_start, best_pol = cand, start[c, q], pol
        last_map[c] = best_map
        back_start[c, tt] = best_start
        back_pol[c, tt] = best_pol
        # prune: within prune_nats of the best, then the max_particles best (stable)
        cnt = npart[c]
        best = -np.inf
        for k in range(cnt):
            q = order[c, k]
            score[k] = _pymax(value[c, q, 0], value[c, q, 1])
            best = _pymax(best, score[k])
        kept = 0
        for k in range(cnt):
            if score[k] >= best - prune_nats:
                order[c, kept] = order[c, k]
                score[kept] = score[k]
                kept += 1
        if kept > max_particles:
            for k in range(1, kept):  # insertion sort, descending, stable
                q, sk = order[c, k], score[k]
                i = k - 1
                while i >= 0 and score[i] < sk:
                    order[c, i + 1] = order[c, i]
                    score[i + 1] = score[i]
                    i -= 1
                order[c, i + 1] = q
                score[i + 1] = sk
            kept = max_particles
        npart[c] = kept
        out_policy[r], out_p[r] = _current(value, order, c, npart[c])
    return 0


# ---------------------------------------------------------------------------- Python API
def reference_paths(
    library: PolicyLibrary, xy: FloatArray, heading: float
) -> dict[str, Path | None]:
    """Reference path of each policy for a car at ``xy`` (2,) m with ``heading`` rad.

    The same paths the CHAMP kernel makes for a new candidate change point (what
    :meth:`PolicyLibrary.paths` returns); for inspection, tests and figures.
    """
    road, prm, tab = library.road, library.params, library.tables
    ids, _, along = road.nearest_lane(
        np.asarray(xy, dtype=np.float64)[None], np.array([heading]), prm.max_angle
    )
    lane = list(road.lanes).index(ids[0])
    m = max(tab.max_points, 2)
    px, py, ps = np.zeros((1, 1, 2, m)), np.zeros((1, 1, 2, m)), np.zeros((1, 1, 2, m))
    lk, mg, stop = _build_paths(
        lane, float(along[0]), prm.horizon, prm.merge_reach, tab.kind, tab.approach, tab.length,
        tab.pt0, tab.npt, tab.pool_xy, tab.pool_cum, tab.pool_seg, tab.ring_next,
        tab.conn_next, tab.exit_fix, tab.entry_fix, tab.fix0, tab.fixn, tab.fix_xy,
        px, py, ps, 0, 0, np.zeros(m),
    )  # fmt: skip
    out: dict[str, Path | None] = {}
    for pol, count, stops in ((0, lk, False), (1, mg, bool(stop))):
        if count == 1:
            raise PolicyError("a reference path needs two distinct points")
        out[POLICY_NAMES[pol]] = (
            Path(
                np.column_stack([px[0, 0, pol, :count], py[0, 0, pol, :count]]),
                ps[0, 0, pol, :count].copy(),
                stops,
            )
            if count
            else None
        )
    return out


class BatchChamp:
    """Online CHAMP for many tracks at once: one compiled kernel call per frame.

    Every car's candidate change points ("particles") and, for each, both policies'
    simulations and running residual sums live in arrays (cars x particles x policies);
    :meth:`update` advances all cars of a frame in one call of a numba kernel, which also
    makes a new particle's two reference paths from the lane tables of the
    :class:`~predictor.policies.PolicyLibrary`. The answers are those of the per-car
    recursion of the module docstring, bit for bit.

    Args:
        library: Reference paths on the road map.
        dt: Sample period, s.
        params: Prior and pruning.
        capacity: Cars to allocate for at first (grows as needed).
    """

    def __init__(
        self,
        library: PolicyLibrary,
        dt: float,
        params: ChampParams | None = None,
        capacity: int = 16,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.library = library
        self.dt = dt
        self.params = params or ChampParams()
        self.prior = LengthPrior(self.params, dt)
        self.matcher = LaneMatcher(library.road)
        prm, pp = self.params, library.params
        self._log_ppi = np.array([math.log(w) if w > 0 else NEG_INF for w in prm.policy_prior])
        self._half_k = np.array([0.5 * POLICY_K[p] for p in POLICY_NAMES])
        var_xy, var_h = pp.xy_std**2, pp.heading_std**2
        norm = math.log(2 * math.pi * var_xy) + 0.5 * math.log(2 * math.pi * var_h)
        self._noise = np.array([var_xy, var_h, norm])
        self._ctrl = np.array(
            [pp.lookahead_time, pp.lookahead_min, pp.lookahead_max, pp.max_yaw_rate]
        )
        self._geo = np.array([pp.horizon, pp.merge_reach])
        self._m = max(library.tables.max_points, 2)
        self._pp = prm.max_particles + 1
        self._slot: dict[str, int] = {}
        self._free: list[int] = []
        self._cap = 0
        self._hist = 0
        self._log_g = np.zeros(0)
        self._log_surv = np.zeros(0)
        self._log_n = np.zeros(0)
        self._scratch = np.zeros(self._m)
        self._used = np.zeros(self._pp, dtype=np.int64)
        self._score = np.zeros(self._pp)
        self._sims = np.zeros((2 * self._pp, 3), dtype=np.int64)
        self._work = np.zeros((2 * self._pp, 4))
        self._grow_cars(max(int(capacity), 1))
        self._grow_history(64)
        self._grow_prior(256)

    # ------------------------------------------------------------------ storage
    def _grow_cars(self, cap: int) -> None:
        old, pp, m, h = self._cap, self._pp, self._m, self._hist

        def grown(a: NDArray[Any] | None, shape: tuple[int, ...], dtype: type, fill: float) -> Any:
            out: NDArray[Any] = np.full((cap, *shape), fill, dtype=dtype)
            if a is not None and old:
                out[:old] = a
            return out

        g = getattr
        self._t = grown(g(self, "_t", None), (), np.int64, -1)
        self._nsamp = grown(g(self, "_nsamp", None), (), np.int64, 0)
        self._npart = grown(g(self, "_npart", None), (), np.int64, 0)
        self._last_map = grown(g(self, "_last_map", None), (), np.float64, 0.0)
        self._order = grown(g(self, "_order", None), (pp,), np.int64, 0)
        self._start = grown(g(self, "_start", None), (pp,), np.int64, 0)
        self._prev_map = grown(g(self, "_prev_map", None), (pp,), np.float64, 0.0)
        self._value = grown(g(self, "_value", None), (pp, 2), np.float64, NEG_INF)
        self._sim = grown(g(self, "_sim", None), (pp, 2, 6), np.float64, 0.0)
        self._st = grown(g(self, "_st", None), (pp, 2, 6), np.int64, 0)
        self._path_x = grown(g(self, "_path_x", None), (pp, 2, m), np.float64, 0.0)
        self._path_y = grown(g(self, "_path_y", None), (pp, 2, m), np.float64, 0.0)
        self._path_s = grown(g(self, "_path_s", None), (pp, 2, m), np.float64, 0.0)
        if h:
            self._back_start = grown(g(self, "_back_start", None), (h,), np.int64, 0)
            self._back_pol = grown(g(self, "_back_pol", None), (h,), np.int64, 0)
            self._first = grown(g(self, "_first", None), (h,), np.int64, 0)
        self._free.extend(range(cap - 1, old - 1, -1))
        self._cap = cap

    def _grow_history(self, h: int) -> None:
        old = self._hist

        def grown(a: NDArray[np.int64] | None) -> NDArray[np.int64]:
            out = np.zeros((self._cap, h), dtype=np.int64)
            if a is not None and old:
                out[:, :old] = a
            return out

        self._back_start = grown(getattr(self, "_back_start", None))
        self._back_pol = grown(getattr(self, "_back_pol", None))
        self._first = grown(getattr(self, "_first", None))
        self._hist = h

    def _grow_prior(self, n: int) -> None:
        start = len(self._log_g)
        new = range(start, n)
        self._log_g = np.concatenate([self._log_g, [self.prior.log_g(k) for k in new]])
        # math.log of the segment length, as the per-car code took it (log 0 unused)
        self._log_n = np.concatenate([self._log_n, [math.log(k) if k else 0.0 for k in new]])
        self._log_surv = np.concatenate([self._log_surv, [self.prior.log_survival(k) for k in new]])

    # ------------------------------------------------------------------ API
    @property
    def track_ids(self) -> tuple[str, ...]:
        """Tracks currently held, oldest first."""
        return tuple(self._slot)

    def samples(self, track_id: str) -> int:
        """Observations taken so far of ``track_id``."""
        return int(self._nsamp[self._slot_of(track_id)])

    def particles(self, track_id: str) -> int:
        """Candidate change points currently kept for ``track_id``."""
        return int(self._npart[self._slot_of(track_id)])

    def _slot_of(self, track_id: str) -> int:
        try:
            return self._slot[track_id]
        except KeyError:
            raise KeyError(f"CHAMP holds no track {track_id!r}") from None

    def update(
        self,
        ids: Sequence[str],
        xy: FloatArray,
        heading: FloatArray,
        speed: FloatArray,
        match: tuple[NDArray[np.intp], FloatArray] | None = None,
    ) -> tuple[NDArray[np.intp], FloatArray]:
        """Take one observation of each listed car (new ids start new tracks).

        Args:
            ids: (N,) track ids, each at most once.
            xy: (N, 2) positions, m.
            heading: (N,) rad.
            speed: (N,) m/s (drives the policies' simulations).
            match: Lane index into ``list(road.lanes)`` (N,) and arc position on it (N,,
                m) of each car's ``xy``/``heading`` with ``max_angle =
                library.params.max_angle``, if the caller has it (else computed).

        Returns:
            Index into POLICY_NAMES of each car's current policy (N,) and its posterior
            probability (N,).

        Raises:
            SegmentationError: A non-finite observation (nothing is updated then).
        """
        n = len(ids)
        xy = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(n, 2))
        heading = np.ascontiguousarray(np.asarray(heading, dtype=np.float64).reshape(n))
        speed = np.ascontiguousarray(np.asarray(speed, dtype=np.float64).reshape(n))
        out_policy = np.zeros(n, dtype=np.intp)
        out_p = np.zeros(n)
        if n == 0:
            return out_policy, out_p
        finite = np.isfinite(xy).all(axis=1) & np.isfinite(heading) & np.isfinite(speed)
        if not finite.all():
            bad = ids[int(np.argmin(finite))]
            at = self._nsamp[self._slot[bad]] if bad in self._slot else 0
            raise SegmentationError(f"non-finite observation of track {bad!r} at sample {at}")
        if len(set(ids)) != n:
            raise ValueError("update: each track id may appear at most once per frame")
        slot_of = self._slot
        new = [car for car in ids if car not in slot_of]
        if new:
            if len(new) > len(self._free):
                self._grow_cars(max(2 * self._cap, self._cap + len(new)))
            fresh = [self._free.pop() for _ in new]
            slot_of.update(zip(new, fresh, strict=True))
            _reset_kernel(np.array(fresh, dtype=np.int64), self._t, self._nsamp, self._npart,
                          self._last_map)  # fmt: skip
        slots = np.array([slot_of[car] for car in ids], dtype=np.int64)
        top = int(self._t[slots].max()) + 2  # the highest step this frame can reach, + 1
        if top >= self._hist:
            self._grow_history(max(2 * self._hist, top + 1))
        if top + 1 >= len(self._log_g):
            self._grow_prior(max(2 * len(self._log_g), top + 2))
        if match is None:
            lane, _, along = self.matcher.match(xy, heading, self.library.params.max_angle)
        else:
            lane = np.ascontiguousarray(match[0], dtype=np.intp).reshape(n)
            along = np.ascontiguousarray(match[1], dtype=np.float64).reshape(n)
        tab, prm = self.library.tables, self.params
        err = _update_kernel(
            slots, xy, heading, speed, lane, along, self.dt, prm.stop_speed, prm.prune_nats,
            prm.max_particles, self._log_ppi, self._half_k, self._log_g, self._log_surv,
            self._log_n, self._ctrl, self._noise, self._geo, tab.kind, tab.approach,
            tab.length, tab.pt0, tab.npt, tab.pool_xy, tab.pool_cum, tab.pool_seg,
            tab.ring_next, tab.conn_next,
            tab.exit_fix, tab.entry_fix, tab.fix0, tab.fixn, tab.fix_xy, self._t, self._nsamp,
            self._npart, self._last_map, self._order, self._start, self._prev_map,
            self._value, self._sim, self._st, self._path_x, self._path_y, self._path_s,
            self._back_start, self._back_pol, self._first, self._scratch, self._used,
            self._score, self._sims, self._work, out_policy, out_p,
        )  # fmt: skip
        if err == _ERR_PATH:
            raise PolicyError("a reference path needs two distinct points")
        return out_policy, out_p

    def current(self, track_id: str) -> tuple[int, float]:
        """Index into POLICY_NAMES of ``track_id``'s current policy, and its probability."""
        c = self._slot_of(track_id)
        if self._npart[c] == 0:
            raise SegmentationError("no observation yet")
        pol, p = _current(self._value, self._order, c, int(self._npart[c]))
        return int(pol), float(p)

    def drop(self, ids: Iterable[str]) -> None:
        """Forget the tracks ``ids`` (their tracks ended); unknown ids are ignored."""
        for car in ids:
            c = self._slot.pop(car, None)
            if c is not None:
                self._free.append(c)

    def segments(self, track_id: str) -> list[Segment]:
        """MAP segmentation of ``track_id``'s samples so far (Viterbi backtracking)."""
        c = self._slot_of(track_id)
        npart = int(self._npart[c])
        if npart == 0:
            return []
        t = int(self._t[c])
        best, arg = NEG_INF, (0, 0)
        for q in self._order[c, :npart]:  # the last segment is still open: survival prior
            for pol in range(len(POLICY_NAMES)):
                val = float(self._value[c, q, pol])
                if val > best:
                    best, arg = val, (int(self._start[c, q]), pol)
        steps = [(arg[0], t, arg[1])]
        start = arg[0]
        back_start, back_pol = self._back_start[c], self._back_pol[c]
        while start > 0:
            prev_start, pol = int(back_start[start - 1]), int(back_pol[start - 1])
            steps.append((prev_start, start - 1, pol))
            start = prev_start
        steps.reverse()
        # back from recursion steps to samples: standing samples join the step before them
        first, total = self._first[c], int(self._nsamp[c])
        return [
            Segment(int(first[a]), int(first[b + 1]) - 1 if b < t else total - 1,
                    POLICY_NAMES[pol])
            for a, b, pol in steps
        ]  # fmt: skip


class OnlineChamp:
    """Online CHAMP for one track (a one-car view of :class:`BatchChamp`).

    Args:
        library: Reference paths on the road map.
        dt: Sample period, s.
        params: Prior and pruning.
    """

    _ID = "track"

    def __init__(
        self, library: PolicyLibrary, dt: float, params: ChampParams | None = None
    ) -> None:
        self._batch = BatchChamp(library, dt, params, capacity=1)
        self.library = library
        self.dt = dt
        self.params = self._batch.params
        self.prior = self._batch.prior

    @property
    def samples(self) -> int:
        """Observations taken so far."""
        return self._batch.samples(self._ID) if self._ID in self._batch.track_ids else 0

    @property
    def particles(self) -> int:
        """Candidate change points currently kept."""
        return self._batch.particles(self._ID) if self._ID in self._batch.track_ids else 0

    def update(self, xy: FloatArray, heading: float, speed: float) -> tuple[str, float]:
        """Take the next observation; return the current policy and its probability.

        Args:
            xy: (2,) position, m.
            heading: rad.
            speed: m/s (drives the policies' simulations).
        """
        pt = np.asarray(xy, dtype=np.float64).reshape(1, 2)
        if not (np.all(np.isfinite(pt)) and math.isfinite(heading) and math.isfinite(speed)):
            raise SegmentationError(f"non-finite observation at sample {self.samples}")
        pol, p = self._batch.update([self._ID], pt, np.array([heading]), np.array([speed]))
        return POLICY_NAMES[int(pol[0])], float(p[0])

    def current(self) -> tuple[str, float]:
        """Policy of the most probable current segment, and its posterior probability."""
        if self._ID not in self._batch.track_ids:
            raise SegmentationError("no observation yet")
        pol, p = self._batch.current(self._ID)
        return POLICY_NAMES[pol], p

    def segments(self) -> list[Segment]:
        """MAP segmentation of the samples so far (Viterbi backtracking)."""
        if self._ID not in self._batch.track_ids:
            return []
        return self._batch.segments(self._ID)


def merge_probability(policy: str, probability: float) -> float:
    """P(merge) from CHAMP's current answer: ``policy`` with posterior ``probability``."""
    return probability if policy == "merge" else 1.0 - probability


def segment_track(
    xy: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    dt: float,
    road: RoadMap,
    params: ChampParams | None = None,
    policy_params: PolicyParams | None = None,
) -> tuple[list[Segment], list[str], FloatArray]:
    """Segment one track offline, and report the online answer at every sample.

    Args:
        xy: (K, 2) positions, m.
        heading: (K,) rad.
        speed: (K,) m/s.
        dt: Sample period, s.
        road: The roundabout.
        params: Prior and pruning.
        policy_params: Controller and residual model.

    Returns:
        The MAP segments, the online current policy at each sample (from the data up to
        that sample) and its probability (K,).
    """
    k = len(xy)
    if k < 2:
        raise SegmentationError(f"a track needs at least 2 samples to segment, got {k}")
    champ = OnlineChamp(PolicyLibrary(road, policy_params), dt, params)
    online: list[str] = []
    prob = np.empty(k)
    for i in range(k):
        pol, p = champ.update(xy[i], float(heading[i]), float(speed[i]))
        online.append(pol)
        prob[i] = p
    return champ.segments(), online, prob
