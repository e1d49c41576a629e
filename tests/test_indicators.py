"""Turn indicators: the likelihood ratio by hand, and the stack's window of detections."""

from __future__ import annotations

import math

import numpy as np
import pytest

from predictor.indicators import IndicatorModel, exit_likelihood_ratio
from predictor.stack import PredictionStack, _Context

from .test_stack import _road, _route_track


def test_exit_likelihood_ratio_by_hand() -> None:
    # LR = c (1-m)^k m^(n-k) / (f^k (1-f)^(n-k)) + (1 - c), c=0.5, m=0.2, f=0.02
    got = exit_likelihood_ratio(np.array([1, 0, 0]), np.array([1, 1, 0]), IndicatorModel())
    np.testing.assert_allclose(
        got,
        [
            0.5 * 0.8 / 0.02 + 0.5,  # 20.5
            0.5 * 0.2 / 0.98 + 0.5,  # 0.6020408
            1.0,
        ],
        rtol=1e-12,
    )
    sure = IndicatorModel(compliance=1.0, miss_rate=0.2, false_rate=0.02)
    got = exit_likelihood_ratio(np.array([1, 0]), np.array([1, 1]), sure)
    np.testing.assert_allclose(got, [40.0, 0.2 / 0.98], rtol=1e-12)


def test_off_the_ring_the_indicator_buffer_empties() -> None:
    ctx = _Context(capacity=4, window=3)
    s = ctx.slots(["a"])
    ring, off = np.array([True]), np.array([False])
    right, dark = np.array([1], np.int8), np.array([0], np.int8)
    ctx.indicators(s, right, ring)
    ctx.indicators(s, right, ring)
    assert [int(a[0]) for a in ctx.detections(s)] == [2, 2]
    ctx.indicators(s, right, off)  # off the ring: forgotten, and not counted
    assert [int(a[0]) for a in ctx.detections(s)] == [0, 0]
    ctx.indicators(s, dark, ring)  # back on the ring: only the new frame
    assert [int(a[0]) for a in ctx.detections(s)] == [0, 1]


def test_stack_frames_carry_the_indicator_ratio() -> None:
    road = _road("paper")
    track = _route_track(road, 0, 2)
    stack = PredictionStack(road, 0.1)
    z = np.column_stack([track.x, track.y, track.heading])
    kinds = []
    sig = []
    for k in range(len(z)):
        f = stack.step(k * 0.1, ["car"], z[k : k + 1], indicators=np.array([0], np.int8))
        if not f.ids:
            continue
        assert f.exit_signal is not None
        kinds.append(list(road.lanes.values())[int(f.lane[0])].kind)
        sig.append(float(f.exit_signal[0]))
        assert f.contexts()[0].exit_signal == (None if math.isnan(sig[-1]) else sig[-1])
    on = [i for i, kd in enumerate(kinds) if kd in ("ring", "ring_connection")]
    assert on and all(math.isnan(sig[i]) for i in range(on[0]))  # NaN before the ring
    # dark frames on the ring, n of them: 0.5 + 0.5 (0.2 / 0.98)^n, n capped at 10
    for j, i in enumerate(on[:3]):
        assert sig[i] == pytest.approx(0.5 + 0.5 * (0.2 / 0.98) ** (j + 1), rel=1e-12)
