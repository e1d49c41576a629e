"""Estimate every track of a trajectory table: the tracker run offline, and a smoother.

:func:`estimate_tracks` feeds a :class:`~predictor.tracks.Tracks` table to the tracker
of a :class:`~predictor.stack.PredictionStack` one time step at a time (all vehicles of a
step in one batched call) and returns the estimates as a table of the same rows, with columns
``x, y, heading, speed, yaw_rate`` replaced by the estimates and ``std_<name>`` columns for
their standard deviations. Gaps in a track (missing samples) are predict-only steps.

The first ``init_samples - 1`` rows of each track are estimated after the fact, from
the measurements the track was initialised with (see :mod:`predictor.tracker`); every
later row uses only measurements up to its own time (causal), unless ``smooth=True``.

``smooth=True`` runs the unscented Rauch-Tung-Striebel smoother (Sarkka 2008) backwards
over each track's filtered states: offline, it uses the whole track.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from predictor.ctrv import STATE_DIM, ctrv_transition
from predictor.roadmap import RoadMap
from predictor.tracker import FilterParams
from predictor.tracks import Tracks, wrap_angle
from predictor.ukf import BatchUKF, MerweSigmaPoints, symmetrise

FloatArray = NDArray[np.float64]
STATE_COLUMNS = ("x", "y", "heading", "speed", "yaw_rate")


@dataclass(frozen=True)
class TrackEstimates:
    """Per-row estimates of a table.

    Attributes:
        x: (N, 5) states of the table's rows.
        P: (N, 5, 5) covariances.
        causal: (N,) True where the estimate used measurements up to that row's time only.
    """

    x: FloatArray
    P: FloatArray
    causal: NDArray[np.bool_]


def run_filter(
    tracks: Tracks,
    params: FilterParams | None = None,
    road: RoadMap | None = None,
    smooth: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> TrackEstimates:
    """Filter (and optionally smooth) every track of ``tracks``; one estimate per row.

    The table goes through :meth:`PredictionStack.frames <predictor.stack.PredictionStack.frames>`
    (tracking only); ``progress(done, total)`` is called after each frame.
    """
    from predictor.stack import PredictionStack

    params = params or FilterParams()
    n = len(tracks)
    if n == 0:
        return TrackEstimates(np.zeros((0, 5)), np.zeros((0, 5, 5)), np.zeros(0, dtype=bool))
    dt = tracks.time_step()
    groups = tracks.groups()
    short = [tid for tid, idx in groups if len(idx) < params.init_samples]
    if short:
        raise ValueError(
            f"track {short[0]!r} has fewer than {params.init_samples} rows, too short to "
            f"initialise a filter ({len(short)} such track(s))"
        )
    t0 = float(np.min(tracks.time))
    stack = PredictionStack(road, dt, filter_params=params, segment=False)
    out_x = np.full((n, STATE_DIM), np.nan)
    out_p = np.full((n, STATE_DIM, STATE_DIM), np.nan)
    causal = np.zeros(n, dtype=bool)
    # per track, the filtered history of every tick (with predict-only ticks), for smoothing
    history: dict[str, list[tuple[int, int, FloatArray, FloatArray, FloatArray]]] = {}
    prior = np.array(params.mode_prior)
    for step in stack.frames(tracks, progress=progress, every_row=True):
        f = step.frame
        k = round((f.time - t0) / dt)
        for tid, b in f.births.items():
            rows = step.birth_rows[tid]
            for j in range(len(b.times) - 1):
                history.setdefault(tid, []).append(
                    (k - len(b.times) + 1 + j, int(rows[j]), b.x[j], b.P[j], prior)
                )
        for i, tid in enumerate(f.ids):
            history.setdefault(tid, []).append(
                (k, int(step.car_rows[i]), f.x[i], f.P[i], f.mode_probabilities[i])
            )
    for hist in history.values():
        hist.sort(key=lambda item: item[0])
        ticks = np.array([h[0] for h in hist])
        rows = np.array([h[1] for h in hist])
        xs = np.array([h[2] for h in hist])
        ps = np.array([h[3] for h in hist])
        mus = np.array([h[4] for h in hist])
        first_causal = ticks[0] + params.init_samples - 1
        if smooth:
            xs, ps = rts_smooth(xs, ps, mus, dt, params)
        have = rows >= 0
        out_x[rows[have]], out_p[rows[have]] = xs[have], ps[have]
        causal[rows[have]] = (not smooth) and (ticks[have] >= first_causal)
    missing = np.flatnonzero(~np.all(np.isfinite(out_x), axis=1))
    if missing.size:  # cannot happen for valid tables; a clear message if it does
        i = int(missing[0])
        tid = str(tracks.track_id[i])
        raise RuntimeError(f"no estimate for track {tid!r} at t={tracks.time[i]} s")
    return TrackEstimates(out_x, out_p, causal)


def rts_smooth(
    xs: FloatArray, ps: FloatArray, mus: FloatArray, dt: float, params: FilterParams
) -> tuple[FloatArray, FloatArray]:
    """Unscented RTS smoother over one track's filtered states ``xs: (K, 5)``, ``ps: (K, 5, 5)``.

    ``mus: (K, M)`` are the filter's mode probabilities: the process noise of each step is
    their mixture of the modes' Q (one mode: the paper's Q). The sigma-point predictions
    of every step are computed in one batch (they depend on the filtered states only);
    the backward pass is then a short recursion.
    """
    k_len = len(xs)
    if k_len < 2:
        return xs.copy(), ps.copy()
    ukf = BatchUKF(
        MerweSigmaPoints(STATE_DIM, params.alpha, params.beta, params.kappa),
        ctrv_transition,
        lambda s: s[..., :3],
        x_angles=(2,),
    )
    wm, wc = ukf.points.weights()
    sig = ukf.sigma_points(xs[:-1], ps[:-1])  # (K-1, S, 5)
    sig_f = ctrv_transition(sig, dt)
    q_modes = params.process_covariances(np.repeat(xs[:-1, 2:3], len(params.modes), axis=1), dt)
    q = np.einsum("km,kmij->kij", mus[:-1], q_modes)
    xb = np.einsum("s,nsd->nd", wm, sig_f)
    xb[:, 2] = np.arctan2(
        np.einsum("s,ns->n", wm, np.sin(sig_f[:, :, 2])),
        np.einsum("s,ns->n", wm, np.cos(sig_f[:, :, 2])),
    )
    df = sig_f - xb[:, None, :]
    df[..., 2] = wrap_angle(df[..., 2])
    dx = sig - xs[:-1, None, :]
    dx[..., 2] = wrap_angle(dx[..., 2])
    pb = symmetrise(np.einsum("s,nsi,nsj->nij", wc, df, df) + q)
    cross = np.einsum("s,nsi,nsj->nij", wc, dx, df)
    gain = np.linalg.solve(pb, np.swapaxes(cross, 1, 2)).swapaxes(1, 2)  # C = Pxb Pb^-1
    xs_s = xs.copy()
    ps_s = ps.copy()
    for k in range(k_len - 2, -1, -1):
        diff = xs_s[k + 1] - xb[k]
        diff[2] = wrap_angle(diff[2])
        xs_s[k] = xs[k] + gain[k] @ diff
        xs_s[k, 2] = wrap_angle(xs_s[k, 2])
        ps_s[k] = symmetrise(ps[k] + gain[k] @ (ps_s[k + 1] - pb[k]) @ gain[k].T)
    return xs_s, ps_s


def estimate_tracks(
    tracks: Tracks,
    params: FilterParams | None = None,
    road: RoadMap | None = None,
    smooth: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> Tracks:
    """The table of estimates (the ``estimate`` command's format) for the rows of ``tracks``.

    Columns: ``track_id, time, x, y, heading, speed, yaw_rate`` (estimates; heading in
    (-pi, pi]), ``lane_id`` and ``policy`` passed through when present, then
    ``std_x, std_y, std_heading, std_speed, std_yaw_rate`` (m, m, rad, m/s, rad/s).
    """
    est = run_filter(tracks, params, road, smooth, progress)
    std = np.sqrt(np.maximum(np.diagonal(est.P, axis1=1, axis2=2), 0.0))
    extra = {f"std_{name}": std[:, i] for i, name in enumerate(STATE_COLUMNS)}
    return Tracks(
        track_id=tracks.track_id,
        time=tracks.time,
        x=est.x[:, 0],
        y=est.x[:, 1],
        heading=wrap_angle(est.x[:, 2]),
        speed=est.x[:, 3],
        yaw_rate=est.x[:, 4],
        lane_id=tracks.lane_id,
        policy=tracks.policy,
        indicator=tracks.indicator,
        extra=extra,
    )
