"""Each driver's speed factor: the grid posterior, and the stack that keeps it per car."""

import math

import numpy as np
import pytest
from scipy import stats

from predictor.speed_factor import SpeedFactorModel, update_factors
from predictor.stack import PredictionStack

from .test_stack import _road


def _run(  # type: ignore[no-untyped-def]
    model: SpeedFactorModel, frames: list[tuple[float, float, float]], weight: float, every=1
):
    """The log posterior and mean after ``frames`` of (speed, std, limit), by the kernel
    (slot 0, whose turn is every ``every``-th frame from the first)."""
    grid = model.grid()
    loglik = model.log_prior()[None].copy()
    w = np.exp(loglik[0] - loglik[0].max())
    means = np.array([(w * grid).sum() / w.sum()])
    slot = np.zeros(1, dtype=np.intp)
    for k, (v, s, lim) in enumerate(frames):
        update_factors(loglik, means, slot, np.array([v]), np.array([s]), np.array([lim]),
                       grid, weight, model.free_share, model.min_speed_std, model.min_ratio,
                       k, every)  # fmt: skip
    return loglik[0], float(means[0])


def test_the_posterior_is_the_prior_times_the_mixture_likelihood_by_scipy() -> None:
    """Prior N(1, 0.1) times, per frame, (pi N(v; f L, s) + (1 - pi) P(v | held back))^w,
    P(v | held back) = (Phi((f L - v) / s) - Phi(-v / s)) / (f L), from scipy.stats; a
    frame under 0.7 L (9 m/s at 13.89) is no evidence, nor is a std under 0.1 m/s."""
    model = SpeedFactorModel()
    frames = [(14.5, 0.7, 13.89), (9.0, 0.5, 13.89), (10.0, 0.5, 13.89), (8.6, 0.03, 8.33)]
    w = 0.1
    got, mean = _run(model, frames, w)
    f = model.grid()
    log_post = stats.norm.logpdf(f, 1.0, 0.1)
    for v, s, lim in [(14.5, 0.7, 13.89), (10.0, 0.5, 13.89), (8.6, 0.1, 8.33)]:
        fl = f * lim
        free = stats.norm.pdf(v, fl, s)
        held = (stats.norm.cdf((fl - v) / s) - stats.norm.cdf(-v / s)) / fl
        with np.errstate(divide="ignore"):  # far tails underflow to 0: log -inf there
            log_post += w * np.log(0.5 * free + 0.5 * held)
    post = np.exp(log_post - log_post.max())
    np.testing.assert_allclose(np.exp(got - got.max()), post, rtol=1e-9, atol=1e-12)
    assert mean == pytest.approx(float((post * f).sum() / post.sum()), rel=1e-12)
    # every other frame: frames 0 and 2 count (14.5 and 10 m/s), 1 and 3 are not its turn
    got, _ = _run(model, frames, w, every=2)
    log_post = stats.norm.logpdf(f, 1.0, 0.1)
    for v, s, lim in [(14.5, 0.7, 13.89), (10.0, 0.5, 13.89)]:
        fl = f * lim
        free = stats.norm.pdf(v, fl, s)
        held = (stats.norm.cdf((fl - v) / s) - stats.norm.cdf(-v / s)) / fl
        log_post += w * np.log(0.5 * free + 0.5 * held)
    post = np.exp(log_post - log_post.max())
    np.testing.assert_allclose(np.exp(got - got.max()), post, rtol=1e-9, atol=1e-12)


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


def test_the_stack_estimates_each_drivers_factor_and_hands_it_to_the_forecaster() -> None:
    road = _road("paper")
    approach = next(lid for lid, ln in road.lanes.items() if ln.kind == "approach")
    entry = next(lid for lid, ln in road.lanes.items() if ln.kind == "entry_connection")
    limit = road.lane(approach).speed
    assert limit is not None
    fast = _lane_run(road, approach, 1.15 * limit, 3.0)
    # a junction lane's limit does not count (the matched lane and the binding one differ)
    odd = _lane_run(road, entry, 2.0 * road.lane(entry).speed, 3.0, start=2.0)
    stack = PredictionStack(road, 0.1, filtered=False)
    off = PredictionStack(road, 0.1, filtered=False, speed_factor_model=None)
    for k in range(len(odd)):
        frame = stack.observe(0.1 * k, ["a", "b"], np.vstack([fast[k], odd[k]]))
        bare = off.observe(0.1 * k, ["a", "b"], np.vstack([fast[k], odd[k]]))
    assert frame.speed_factor is not None
    assert frame.speed_factor[0] == pytest.approx(1.15, abs=0.01)
    assert frame.speed_factor[1] == pytest.approx(1.0, abs=1e-6)
    ctx = frame.contexts()
    assert ctx[0].speed_factor == frame.speed_factor[0]
    assert bare.speed_factor is None and bare.contexts()[0].speed_factor is None
    # a new car in the slot the fast one freed (the last freed, the first reused) starts
    # from the prior again
    stack.observe(10.0, ["a"], fast[-1:])
    again = stack.observe(10.1, ["c"], odd[:1])
    assert again.speed_factor is not None
    assert again.speed_factor[0] == pytest.approx(1.0, abs=1e-6)
