import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from predictor.ctrv import ctrv_transition, process_covariance
from predictor.estimation import estimate_tracks, run_filter
from predictor.roadmap import load_sumo_net, synthesize_map
from predictor.tracker import PAPER_UKF, FilterParams, Tracker, initial_state
from predictor.tracks import Tracks, wrap_angle
from predictor.ukf import BatchUKF, MerweSigmaPoints
from roundabout_env.scenarios import get_scenario

DT = 0.1


def circle(n: int, v: float = 8.0, radius: float = 25.0, centre=(10.0, -3.0), phase: float = 0.0):  # type: ignore[no-untyped-def]
    """A car driving counter-clockwise on a circle: (n, 5) true CTRV states."""
    omega = v / radius
    a = phase + omega * DT * np.arange(n)
    x = centre[0] + radius * np.cos(a)
    y = centre[1] + radius * np.sin(a)
    heading = wrap_angle(a + math.pi / 2)
    return np.column_stack([x, y, heading, np.full(n, v), np.full(n, omega)])


def table(
    states: dict[str, tuple[int, np.ndarray]], rng: np.random.Generator, noise: float = 0.5
) -> tuple[Tracks, np.ndarray]:
    """Noisy measurement table of several tracks, each starting at a tick; also the truth."""
    ids, times, z, truth = [], [], [], []
    for tid, (start, s) in states.items():
        ids += [tid] * len(s)
        times.append((start + np.arange(len(s))) * DT)
        zz = s[:, :3] + rng.normal(0.0, noise, (len(s), 3))
        zz[:, 2] = wrap_angle(zz[:, 2])
        z.append(zz)
        truth.append(s)
    zs = np.concatenate(z)
    return Tracks(
        np.array(ids), np.concatenate(times), zs[:, 0], zs[:, 1], zs[:, 2]
    ), np.concatenate(truth)


def test_initial_state_is_fitted_from_the_first_measurements() -> None:
    s = circle(8, v=11.0, radius=30.0)
    x0, p0 = initial_state(np.arange(8) * DT, s[:, :3], FilterParams())
    assert x0[3] == pytest.approx(11.0, rel=0.01)
    assert abs(wrap_angle(x0[2] - s[0, 2])) < 0.01
    assert x0[4] == pytest.approx(11.0 / 30.0, abs=0.02)
    assert x0[:2] == pytest.approx(s[0, :2], abs=0.01)
    assert np.all(np.linalg.eigvalsh(p0) > 0)


def test_tracker_converges_on_a_circle_and_estimates_hidden_speed_and_yaw_rate() -> None:
    rng = np.random.default_rng(1)
    s = circle(400)
    tracks, truth = table({"a": (0, s)}, rng)
    est = run_filter(tracks)
    late = slice(100, None)
    assert np.mean(np.abs(est.x[late, 3] - 8.0)) < 0.4
    assert np.mean(np.abs(est.x[late, 4] - 8.0 / 25.0)) < 0.05
    err = np.hypot(*(est.x[late, :2] - truth[late, :2]).T)
    assert np.mean(err) < 0.3  # well below the 0.5 m measurement noise per axis
    assert not np.any(est.causal[:7]) and np.all(est.causal[7:])


def test_one_mode_tracker_is_exactly_the_papers_ukf() -> None:
    rng = np.random.default_rng(2)
    s = circle(60)
    tracks, _ = table({"a": (0, s)}, rng)
    params = PAPER_UKF
    est = run_filter(tracks, params)
    # the same filter by hand: fit, then predict/update with BatchUKF
    z = np.column_stack([tracks.x, tracks.y, tracks.heading])
    x, p = initial_state(tracks.time[:8], z[:8], params)
    ukf = BatchUKF(MerweSigmaPoints(5, params.alpha, params.beta, params.kappa),
                   ctrv_transition, lambda q: q[..., :3], (2,), (2,))  # fmt: skip
    xs, ps = x[None], p[None]
    r = params.measurement_covariance()
    xs, ps, _, _ = ukf.update(xs, ps, z[:1], r)
    for k in range(1, 60):
        q = process_covariance(xs[:, 2], DT, *params.modes[0])
        xs, ps = ukf.predict(xs, ps, DT, q)
        xs, ps, _, _ = ukf.update(xs, ps, z[k : k + 1], r)
        np.testing.assert_allclose(est.x[k], xs[0], atol=1e-9)
        np.testing.assert_allclose(est.P[k], ps[0], atol=1e-9)


def test_births_deaths_gaps_and_growth() -> None:
    rng = np.random.default_rng(3)
    states = {f"v{i}": (3 * i, circle(120, v=6 + i * 0.1, phase=i * 0.3)) for i in range(40)}
    tracks, truth = table(states, rng)
    # cut a gap of 5 samples into one track: those rows are missing measurements
    keep = ~((tracks.track_id == "v3") & (tracks.time > 4.95) & (tracks.time < 5.45))
    tr = Tracker(DT, capacity=4)
    t0, t1 = 0.0, float(np.max(tracks.time))
    seen_capacity = []
    gap_rows = []
    for k in range(round((t1 - t0) / DT) + 1):
        t = k * DT
        rows = np.flatnonzero(np.isclose(tracks.time, t) & keep)
        est = tr.step(t, [str(tracks.track_id[i]) for i in rows], np.column_stack(
            [tracks.x[rows], tracks.y[rows], tracks.heading[rows]]))  # fmt: skip
        seen_capacity.append(tr.capacity)
        in_gap = 4.95 < t < 5.45
        if "v3" in est.ids and not est.measured[est.ids.index("v3")] and in_gap:
            gap_rows.append(t)
            i = est.ids.index("v3")
            truth_row = truth[
                np.flatnonzero((tracks.track_id == "v3") & np.isclose(tracks.time, t))[0]
            ]
            assert np.hypot(*(est.x[i, :2] - truth_row[:2])) < 1.5  # predicted through the gap
    assert len(gap_rows) == 5
    assert max(seen_capacity) >= 40 // 3 and seen_capacity == sorted(seen_capacity)
    # tracks end: after max_missed seconds without data every track is gone
    for k in range(1, 15):
        tr.step(t1 + k * DT, [], np.zeros((0, 3)))
    assert tr.track_ids == []


def test_step_rejects_bad_input() -> None:
    tr = Tracker(DT)
    tr.step(0.0, ["a"], np.array([[0.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match=r"dt is 0\.1"):
        tr.step(0.25, ["a"], np.array([[1.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="twice"):
        tr.step(0.1, ["a", "a"], np.zeros((2, 3)))
    with pytest.raises(ValueError, match="not finite"):
        tr.step(0.1, ["a"], np.array([[np.nan, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="dt must be"):
        Tracker(0.0)


def test_filter_params_validation() -> None:
    with pytest.raises(ValueError, match="xy_std"):
        FilterParams(xy_std=-1.0)
    with pytest.raises(ValueError, match="one per mode"):
        FilterParams(modes=((1.0, 1.0),))
    with pytest.raises(ValueError, match="summing to 1"):
        FilterParams(mode_prior=(0.5, 0.5, 0.5))
    with pytest.raises(ValueError, match="init_samples"):
        FilterParams(init_samples=2)


def test_short_track_is_a_clear_error() -> None:
    s = circle(5)
    tracks, _ = table({"short": (0, s), "long": (0, circle(50))}, np.random.default_rng(0))
    with pytest.raises(ValueError, match="track 'short' has fewer than 8 rows"):
        run_filter(tracks)


def test_smoother_beats_the_causal_filter() -> None:
    tracks, truth = table({"a": (0, circle(300))}, np.random.default_rng(4))
    causal = run_filter(tracks)
    smooth = run_filter(tracks, smooth=True)
    e_c = np.mean(np.hypot(*(causal.x[:, :2] - truth[:, :2]).T))
    e_s = np.mean(np.hypot(*(smooth.x[:, :2] - truth[:, :2]).T))
    assert e_s < 0.7 * e_c
    assert not np.any(smooth.causal)


def _ring_map(shift: float = 0.0):  # type: ignore[no-untyped-def]
    return synthesize_map(np.array([10.0 + shift, -3.0]), ring_radius=25.0, lane_width=3.5,
                          arm_angles=[0.3, 1.9, 3.5, 5.0])  # fmt: skip


def _err(est: np.ndarray, truth: np.ndarray) -> float:
    return float(np.mean(np.hypot(*(est[50:, :2] - truth[50:, :2]).T)))


def test_map_aid_helps_on_the_lane_and_degrades_gracefully_on_a_wrong_map() -> None:
    rng = np.random.default_rng(5)
    states = {f"c{i}": (0, circle(300, phase=i * 1.3)) for i in range(4)}
    tracks, truth = table(states, rng)
    plain = _err(run_filter(tracks).x, truth)
    aided = _err(run_filter(tracks, road=_ring_map()).x, truth)
    assert aided < 0.8 * plain
    for shift in (0.5, 1.0, 2.0, 4.0):  # the map is wrong: shifted by this many metres
        wrong = _err(run_filter(tracks, road=_ring_map(shift=shift)).x, truth)
        assert wrong < 1.1 * plain, shift


def test_map_aid_lets_go_of_a_car_that_drives_beside_its_lane() -> None:
    rng = np.random.default_rng(7)
    # the ring lane is at 25 m; these cars circle at 27 m, between lanes, for a long time
    states = {f"c{i}": (0, circle(300, radius=27.0, phase=i * 1.3)) for i in range(4)}
    tracks, truth = table(states, rng)
    plain = _err(run_filter(tracks).x, truth)
    aided = _err(run_filter(tracks, road=_ring_map()).x, truth)
    assert aided < 1.1 * plain


def test_estimate_tracks_writes_estimates_and_stds() -> None:
    tracks, _ = table(
        {"a": (0, circle(80)), "b": (10, circle(60, phase=2.0))}, np.random.default_rng(6)
    )
    est = estimate_tracks(tracks)
    states = ["x", "y", "heading", "speed", "yaw_rate"]
    assert est.columns() == ["track_id", "time", *states, *[f"std_{c}" for c in states]]
    assert len(est) == len(tracks)
    np.testing.assert_array_equal(est.time, tracks.time)
    assert np.all(est.extra["std_x"] > 0) and np.all(est.extra["std_x"] < 0.5)
    assert np.all(np.abs(est.heading) <= math.pi)
    assert dataclasses.replace(FilterParams(), xy_std=1.0).xy_std == 1.0
    # a sensed indicator column goes through the estimates as it was
    codes = np.arange(len(tracks), dtype=np.int8) % 3
    with_ind = estimate_tracks(dataclasses.replace(tracks, indicator=codes))
    np.testing.assert_array_equal(with_ind.indicator, codes)


REFERENCE = Path(__file__).parent / "data" / "stack_reference.npz"


#: The map aid's settings the reference was recorded with (before they were retuned on
#: recorded roundabouts, see FilterParams).
REFERENCE_AID = FilterParams(lane_std=0.3, lane_bias_limit=0.6)


@pytest.mark.parametrize("scenario", ["paper", "two-lane", "three-arm"])
def test_map_aided_tracker_gives_the_old_codes_answers(scenario: str) -> None:
    """Frame by frame, the same estimates as the numpy tracker before the compiled kernels.

    ``tests/data/stack_reference.npz`` holds the inputs and the old tracker's outputs
    (``scripts/make_stack_reference.py``); they agree to about 1e-11, tested to 1e-9.
    """
    ref = np.load(REFERENCE)
    road = load_sumo_net(get_scenario(scenario).net_file)
    dt = float(ref[f"{scenario}/dt"])
    ids = ref[f"{scenario}/meas_id"]
    z = ref[f"{scenario}/meas_z"]
    tick = np.rint(ref[f"{scenario}/meas_time"] / dt).astype(int)
    tracker = Tracker(dt, REFERENCE_AID, road=road)
    frames, out_ids, xs, ps, mus = [], [], [], [], []
    for f, k in enumerate(range(int(tick.min()), int(tick.max()) + 1)):
        rows = np.flatnonzero(tick == k)
        est = tracker.step(k * dt, [str(i) for i in ids[rows]], z[rows])
        frames += [f] * len(est.ids)
        out_ids += est.ids
        xs.append(est.x)
        ps.append(est.P)
        mus.append(est.mode_probabilities)
    np.testing.assert_array_equal(frames, ref[f"{scenario}/frame"])
    assert out_ids == [str(i) for i in ref[f"{scenario}/id"]]
    np.testing.assert_allclose(np.concatenate(xs), ref[f"{scenario}/x"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.concatenate(ps), ref[f"{scenario}/P"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.concatenate(mus), ref[f"{scenario}/mu"], rtol=0, atol=1e-9)
