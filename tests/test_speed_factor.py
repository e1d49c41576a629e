"""Each driver's speed factor: the grid posterior, and the stack that keeps it per car."""

import math

import numpy as np
import pytest
from scipy import stats

from predictor.speed_factor import SpeedFactorModel, update_factors
from predictor.stack import PredictionStack

from .test_stack import _road


def _run(  # type: ignore[no-untyped-def]
    model: SpeedFactorModel,
    frames: list[tuple[float, float, float]],
    weight: float,
    every=1,
    slot=0,
    loglik=None,
):
    """The log posterior and mean after ``frames`` of (speed, std, limit), by the kernel
    (one car in ``slot``; frame k is its turn when (k + slot) % every == 0)."""
    grid = model.grid()
    rows = np.repeat(model.log_prior()[None], slot + 1, axis=0)
    if loglik is not None:
        rows[slot] = loglik
    w = np.exp(rows[slot] - rows[slot].max())
    means = np.full(slot + 1, (w * grid).sum() / w.sum())
    slots = np.array([slot], dtype=np.intp)
    for k, (v, s, lim) in enumerate(frames):
        update_factors(rows, means, slots, np.array([v]), np.array([s]), np.array([lim]),
                       grid, weight, model.free_share, model.min_speed_std, model.min_ratio,
                       k, every)  # fmt: skip
    return rows[slot], float(means[slot])


def _reference(model: SpeedFactorModel, frames: list[tuple[float, float, float]], w: float):  # type: ignore[no-untyped-def]
    """The posterior on the grid by scipy.stats: the prior N(mean, std) times, per frame,
    (pi N(v; f L, s) + (1 - pi) P(v | held back))^w, with P(v | held back) =
    (Phi((f L - v) / s) - Phi(-v / s)) / (f L): held back, the speed is anywhere in
    [0, f L], plus the estimate's noise."""
    f = model.grid()
    log_post = stats.norm.logpdf(f, model.prior_mean, model.prior_std)
    pi = model.free_share
    for v, s, lim in frames:
        fl = f * lim
        free = stats.norm.pdf(v, fl, s)
        held = (stats.norm.cdf((fl - v) / s) - stats.norm.cdf(-v / s)) / fl
        with np.errstate(divide="ignore"):  # far tails underflow to 0: log -inf there
            log_post += w * np.log(pi * free + (1 - pi) * held)
    post = np.exp(log_post - log_post.max())
    return post, float((post * f).sum() / post.sum())


def test_the_posterior_is_the_prior_times_the_mixture_likelihood_by_scipy() -> None:
    """The kernel against :func:`_reference`. A frame under 0.7 L (9 m/s at 13.89) is no
    evidence, and a std under 0.1 m/s counts as 0.1."""
    model = SpeedFactorModel()
    frames = [(14.5, 0.7, 13.89), (9.0, 0.5, 13.89), (10.0, 0.5, 13.89), (8.6, 0.03, 8.33)]
    w = 0.1
    got, mean = _run(model, frames, w)
    post, want = _reference(model, [(14.5, 0.7, 13.89), (10.0, 0.5, 13.89), (8.6, 0.1, 8.33)], w)
    np.testing.assert_allclose(np.exp(got - got.max()), post, rtol=1e-9, atol=1e-12)
    assert mean == pytest.approx(want, rel=1e-12)
    # another share of free driving, and a slow frame with a wide std, where Phi(-v / s)
    # is not negligible (3 m/s, std 1 m/s, limit 4 m/s)
    other = SpeedFactorModel(free_share=0.3, prior_std=0.2)
    frames = [(3.0, 1.0, 4.0), (4.5, 0.6, 4.0)]
    got, mean = _run(other, frames, 0.5)
    post, want = _reference(other, frames, 0.5)
    np.testing.assert_allclose(np.exp(got - got.max()), post, rtol=1e-9, atol=1e-12)
    assert mean == pytest.approx(want, rel=1e-12)


def test_each_car_takes_its_turn_by_its_slot() -> None:
    """Every other frame: a car in slot 0 counts frames 0 and 2, one in slot 1 frames 1
    and 3."""
    model = SpeedFactorModel()
    frames = [(14.5, 0.7, 13.89), (12.0, 0.5, 13.89), (10.0, 0.5, 13.89), (15.0, 0.6, 13.89)]
    for slot, counted in ((0, [frames[0], frames[2]]), (1, [frames[1], frames[3]])):
        got, mean = _run(model, frames, 0.2, every=2, slot=slot)
        post, want = _reference(model, counted, 0.2)
        np.testing.assert_allclose(np.exp(got - got.max()), post, rtol=1e-9, atol=1e-12)
        assert mean == pytest.approx(want, rel=1e-12)


def test_a_free_driver_gets_its_factor_and_a_held_back_one_stays_near_the_prior() -> None:
    """10 s at 10 Hz of noisy filtered speeds (std 0.7 m/s, the tracker's on paper)."""
    model = SpeedFactorModel()
    rng = np.random.default_rng(3)
    lim = 13.89
    free = [(1.1 * lim + 0.7 * e, 0.7, lim) for e in rng.standard_normal(100)]
    _, mean = _run(model, free, 0.1)
    assert mean == pytest.approx(1.1, abs=0.02)
    # a car held at half the limit (a queue) says nothing: its factor is not 0.5
    held = [(0.5 * lim + 0.7 * e, 0.7, lim) for e in rng.standard_normal(100)]
    _, mean = _run(model, held, 0.1)
    assert mean == pytest.approx(1.0, abs=1e-6)  # the prior's mean on the grid
    # an unknown limit (NaN) is no evidence at all
    _, mean = _run(model, [(20.0, 0.7, math.nan)] * 50, 0.1)
    assert mean == pytest.approx(1.0, abs=1e-6)


def test_bad_settings_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"SpeedFactorModel\.prior_std"):
        SpeedFactorModel(prior_std=0.0)
    with pytest.raises(ValueError, match="free_share"):
        SpeedFactorModel(free_share=1.0)
    with pytest.raises(ValueError, match="prior_mean"):
        SpeedFactorModel(prior_mean=2.0)


def _lane_run(road, lane_id: str, speed: float, seconds: float, start: float = 0.0):  # type: ignore[no-untyped-def]
    """Clean states of a car driving ``lane_id``'s centreline from ``start`` m at ``speed``."""
    shape = road.lane(lane_id).shape
    seg = np.hypot(*np.diff(shape, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.minimum(start + np.arange(0.0, seconds, 0.1) * speed, cum[-1] - 0.5)
    x, y = np.interp(s, cum, shape[:, 0]), np.interp(s, cum, shape[:, 1])
    k = np.clip(np.searchsorted(cum, s), 1, len(shape) - 1)
    d = shape[k] - shape[k - 1]
    return np.column_stack([x, y, np.arctan2(d[:, 1], d[:, 0]), np.full_like(s, speed),
                            np.zeros_like(s)])  # fmt: skip


def _kinds(road, frame) -> list[str]:  # type: ignore[no-untyped-def]
    lanes = list(road.lanes.values())
    return [lanes[i].kind for i in frame.lane]


def test_the_stack_updates_every_car_in_its_turn_and_hands_the_factor_on() -> None:
    """20 cars at 1.15 L on an approach and one on an exit lane (more cars than the first
    16 slots), 3.3 s of clean states with a speed std of 0.7 m/s (P[3, 3] = 0.49): each
    car's factor is the kernel's posterior of its own turns (every 0.5 s at 10 Hz, car i
    in slot i, weight 0.5 s / 1 s), by :func:`_run`. Cars on junction lanes at twice their
    limit keep the prior."""
    road = _road("paper")
    model = SpeedFactorModel()
    lane_of = {k: next(lid for lid, ln in road.lanes.items() if ln.kind == k)
               for k in ("approach", "exit", "entry_connection", "exit_connection",
                         "ring_connection")}  # fmt: skip
    limit = {k: road.lane(v).speed for k, v in lane_of.items()}
    runs = [_lane_run(road, lane_of["approach"], 1.15 * limit["approach"], 3.0)] * 20
    runs.append(_lane_run(road, lane_of["exit"], 1.15 * limit["exit"], 3.0, start=5.0))
    for k in ("entry_connection", "exit_connection", "ring_connection"):
        runs.append(_lane_run(road, lane_of[k], 2.0 * limit[k], 0.3, start=4.0))
    n = len(runs)
    ids = [f"c{i}" for i in range(n)]
    cov = np.diag([0.01, 0.01, 1e-4, 0.49, 1e-4])
    P = np.repeat(cov[None], n, axis=0)

    def drive(stack: PredictionStack, frames: int):  # type: ignore[no-untyped-def]
        for k in range(frames):
            x = np.vstack([r[min(k, len(r) - 1)] for r in runs])
            frame = stack.observe(0.1 * k, ids, x, P)
        return frame

    stack = PredictionStack(road, 0.1, filtered=False)
    frame = drive(stack, 33)  # an odd number: not a whole number of turns
    assert _kinds(road, frame)[-3:] == ["entry_connection", "exit_connection",
                                        "ring_connection"]  # fmt: skip
    assert frame.speed_factor is not None
    for i in range(21):
        v, lim = (runs[i][0, 3], limit["approach"] if i < 20 else limit["exit"])
        _, want = _run(model, [(v, 0.7, lim)] * 33, 0.5, every=5, slot=i)
        assert frame.speed_factor[i] == pytest.approx(want, rel=1e-12), i
        assert want == pytest.approx(1.15, abs=0.03)
    np.testing.assert_allclose(frame.speed_factor[21:], 1.0, atol=1e-6)  # the prior
    ctx = frame.contexts()
    assert [c.speed_factor for c in ctx] == frame.speed_factor.tolist()
    # a reset starts the turns again: the same frames give the same factors
    stack.reset()
    again = drive(stack, 33)
    assert again.speed_factor is not None
    np.testing.assert_array_equal(again.speed_factor, frame.speed_factor)
    # a new car in the slot an old one freed starts from the prior: frame 33 ends c0,
    # "new" takes its slot 0 in frame 34 and drives the approach; its turn is frame 35
    x0 = np.vstack([r[-1] for r in runs[1:]])
    stack.observe(3.3, ids[1:], x0, P[1:])
    for k in range(34, 36):
        got = stack.observe(0.1 * k, ["new", *ids[1:]], np.vstack([runs[0][k - 34], x0]), P)
    assert got.speed_factor is not None
    frames = [(0.0, 0.7, math.nan)] * 34 + [(runs[0][0, 3], 0.7, limit["approach"])] * 2
    _, want = _run(model, frames, 0.5, every=5, slot=0)
    assert want != pytest.approx(1.0, abs=1e-3)  # that one turn moved it
    assert got.speed_factor[0] == pytest.approx(want, rel=1e-12)
    # without the model: no factors
    bare = PredictionStack(road, 0.1, filtered=False, speed_factor_model=None)
    plain = bare.observe(0.0, ids, np.vstack([r[0] for r in runs]), P)
    assert plain.speed_factor is None and plain.contexts()[0].speed_factor is None


def test_frames_without_a_measurement_are_no_evidence() -> None:
    """With the tracker: a car measured for 3 s, then 0.8 s of frames without its
    measurement (the tracker predicts it): its factor does not move in those frames."""
    road = _road("paper")
    approach = next(lid for lid, ln in road.lanes.items() if ln.kind == "approach")
    limit = road.lane(approach).speed
    assert limit is not None
    run = _lane_run(road, approach, 1.15 * limit, 3.8)
    stack = PredictionStack(road, 0.1)
    seen = []
    for k in range(len(run)):
        measured = k < 30
        ids = ["a"] if measured else []
        z = run[k : k + 1, :3] if measured else np.zeros((0, 3))
        frame = stack.step(0.1 * k, ids, z)
        if frame.speed_factor is not None and len(frame.ids):
            seen.append((k, bool(frame.measured[0]), float(frame.speed_factor[0])))
    before = [f for k, _, f in seen if k < 30]
    gap = [(m, f) for k, m, f in seen if k >= 30]
    assert len(gap) == 8 and not any(m for m, _ in gap)
    assert len(set(before[-10:])) > 1  # it moved while measured
    assert {f for _, f in gap} == {before[-1]}
