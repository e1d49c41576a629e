import math
from pathlib import Path

import numpy as np
import pytest

from predictor.forecast import PREVIOUS_MODEL, CarContext, Forecaster, ForecastParams
from predictor.roadmap import synthesize_map

from .test_champ import _map, drive

DT = 0.1


def _state(xy: np.ndarray, heading: float, v: float, omega: float = 0.0) -> np.ndarray:
    return np.array([[xy[0], xy[1], heading, v, omega]])


COV = np.diag([0.04, 0.04, 0.003, 0.1, 0.003])[None]


def _ring_car(road) -> np.ndarray:  # type: ignore[no-untyped-def]
    """A car on the ring between two arms, at 7 m/s with the circle's yaw rate."""
    r = road.ring_lane_radii[0]
    a0 = 0.8
    xy = road.centre + r * np.array([math.cos(a0), math.sin(a0)])
    return _state(xy, a0 + math.pi / 2, 7.0, 7.0 / r)


def test_a_car_on_the_ring_is_forecast_along_the_circle() -> None:
    road = _map()
    r = road.ring_lane_radii[0]
    a0 = 0.8  # between two arms
    xy = road.centre + r * np.array([math.cos(a0), math.sin(a0)])
    fc = Forecaster(road)
    hyps = fc.forecast(_state(xy, a0 + math.pi / 2, 7.0, 7.0 / r), COV, [CarContext(entry_arm=0)])[
        0
    ]
    assert {h.name for h in hyps} >= {"stay"}
    stay = next(h for h in hyps if h.name == "stay")
    # a car on a circle: every forecast point is close to the ring lane
    radius = np.hypot(*(stay.mean - road.centre).T)
    assert np.all(np.abs(radius - r) < 0.6)
    travelled = np.hypot(*(stay.mean[-1] - xy))
    assert travelled == pytest.approx(2 * r * math.sin(7.0 * 3.0 / (2 * r)), rel=0.1)
    assert sum(h.probability for h in hyps) == pytest.approx(1.0)


def test_on_an_approach_every_other_exit_is_a_hypothesis() -> None:
    road = _map()
    xy, heading, _ = drive(road, 0, 2)
    fc = Forecaster(road)
    hyps = fc.forecast(_state(xy[40], float(heading[40]), 7.0), COV)[0]
    assert sorted(h.exit_arm for h in hyps) == [1, 2, 3]
    assert [h.probability for h in hyps] == pytest.approx([1 / 3] * 3)


def test_forecast_follows_a_driven_passage_better_than_the_baselines() -> None:
    road = _map()
    xy, heading, _ = drive(road, 0, 2)
    k = 60  # shortly before the entry junction
    st = _state(xy[k], float(heading[k]), 7.0)
    truth_end = xy[k + 30]
    errs = {}
    for model in ("policy", "ctrv", "cv"):
        hyps = Forecaster(road, model=model).forecast(st, COV, [CarContext(entry_arm=0)])[0]
        errs[model] = min(float(np.hypot(*(h.mean[-1] - truth_end))) for h in hyps)
    assert errs["policy"] < 0.5 * errs["cv"] and errs["policy"] < 0.5 * errs["ctrv"]
    assert errs["policy"] < 1.5


def test_exit_probability_uses_geometry_and_champ() -> None:
    road = _map()
    st = _ring_car(road)
    fc = Forecaster(road)
    prior = fc.forecast(st, COV, [CarContext(entry_arm=3, exits_passed=0)])[0]
    leave = next(h for h in prior if h.exit_arm is not None)
    assert leave.probability == pytest.approx(1 / 3)
    # far from the exit CHAMP's "not merging now" says nothing about it: the prior stands
    far = fc.forecast(st, COV, [CarContext(entry_arm=3, merge_probability=0.01)])[0]
    assert next(h for h in far if h.exit_arm is not None).probability == pytest.approx(1 / 3)
    # 1.25 m before the exit connection of the arm at 1.6 rad (it starts 0.38 rad earlier)
    r = road.ring_lane_radii[0]
    a1 = 1.6 - (3.5 + 6.0) / 25.0 - 0.05
    xy1 = road.centre + r * np.array([math.cos(a1), math.sin(a1)])
    st1 = _state(xy1, a1 + math.pi / 2, 7.0, 7.0 / r)
    sure = fc.forecast(st1, COV, [CarContext(entry_arm=3, merge_probability=0.99)])[0]
    # arms sorted by angle; the posterior clipped to 0.9: odds (1/3)/(2/3) * 0.9/0.1 = 4.5
    assert sure[0].exit_arm == 2 and sure[0].probability == pytest.approx(4.5 / 5.5)


def test_batched_forecast_equals_one_at_a_time() -> None:
    road = _map()
    xy, heading, _ = drive(road, 1, 3)
    rows = [20, 80, 140, 200]
    states = np.vstack([_state(xy[i], float(heading[i]), 7.0) for i in rows])
    covs = np.repeat(COV, len(rows), axis=0)
    fc = Forecaster(road, ForecastParams(interaction=False))  # cars that ignore each other
    batch = fc.forecast(states, covs)
    for i, hyps in enumerate(batch):
        single = fc.forecast(states[i : i + 1], covs[i : i + 1])[0]
        assert [h.name for h in hyps] == [h.name for h in single]
        for a, b in zip(hyps, single, strict=True):
            np.testing.assert_allclose(a.mean, b.mean, atol=1e-9)
            np.testing.assert_allclose(a.cov, b.cov, atol=1e-9)


def test_spread_grows_with_time_and_is_positive_definite() -> None:
    road = synthesize_map(np.zeros(2), ring_radius=20.0, lane_width=3.5, arm_angles=[0.0, 2.0, 4.0])
    xy, heading, _ = drive(road, 0, 1)
    hyps = Forecaster(road).forecast(_state(xy[10], float(heading[10]), 7.0), COV)[0]
    for h in hyps:
        eig = np.linalg.eigvalsh(h.cov)
        assert np.all(eig > 0)
        area = np.sqrt(np.linalg.det(h.cov))
        assert np.all(np.diff(area) > -1e-9)


def test_bad_input() -> None:
    road = _map()
    with pytest.raises(ValueError, match="unknown forecast model"):
        Forecaster(road, model="lstm")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="at most 5 s"):
        ForecastParams(horizon=6.0)
    fc = Forecaster(road)
    with pytest.raises(ValueError, match="not finite"):
        fc.forecast(np.full((1, 5), np.nan), COV)
    with pytest.raises(ValueError, match="contexts"):
        fc.forecast(np.zeros((2, 5)), np.repeat(COV, 2, axis=0), [CarContext()])
    assert fc.forecast(np.zeros((0, 5)), np.zeros((0, 5, 5))) == []


REFERENCE = Path(__file__).parent / "data" / "stack_reference.npz"


@pytest.mark.parametrize("scenario", ["paper", "two-lane", "three-arm"])
def test_same_answers_as_the_per_car_forecaster(scenario: str) -> None:
    """Every stored frame's forecasts (written by the per-car code) are reproduced."""
    from predictor.roadmap import load_sumo_net
    from roundabout_env.scenarios import get_scenario

    ref = np.load(REFERENCE)

    def col(key: str) -> np.ndarray:
        return ref[f"{scenario}/{key}"]

    road = load_sumo_net(get_scenario(scenario).net_file)
    # the per-car code's model: cars alone, CHAMP's posterior at full strength
    fc = Forecaster(road, PREVIOUS_MODEL)
    lane_index = {lid: i for i, lid in enumerate(road.lanes)}
    frame, ids, fc_frame, fc_id = col("frame"), col("id"), col("fc_frame"), col("fc_id")
    frames = np.unique(fc_frame)
    assert len(frames) >= 5
    for f in frames:
        rows = np.flatnonzero(frame == f)
        hyp_rows = np.flatnonzero(fc_frame == f)
        contexts = []
        for car in ids[rows]:
            k = hyp_rows[fc_id[hyp_rows] == car][0]
            entry = int(col("ctx_entry")[k])
            contexts.append(
                CarContext(
                    None if entry < 0 else entry,
                    int(col("ctx_passed")[k]),
                    float(col("ctx_merge")[k]),
                )
            )
        x, p = col("x")[rows], col("P")[rows]
        lanes, _, along = road.nearest_lane(x[:, :2], x[:, 2], fc.params.max_angle)
        match = (np.array([lane_index[i] for i in lanes]), along)
        for got in (fc.forecast(x, p, contexts), fc.forecast(x, p, contexts, match=match)):
            hyps = [h for car in got for h in car]
            assert [c for c, car in zip(ids[rows], got, strict=True) for _ in car] == list(
                fc_id[hyp_rows]
            )
            assert [h.name for h in hyps] == list(col("fc_name")[hyp_rows])
            np.testing.assert_allclose(
                [h.probability for h in hyps], col("fc_prob")[hyp_rows], rtol=0, atol=1e-12
            )
            np.testing.assert_allclose(
                np.array([h.mean for h in hyps]), col("fc_mean")[hyp_rows], rtol=0, atol=1e-9
            )
            np.testing.assert_allclose(
                np.array([h.cov for h in hyps]), col("fc_cov")[hyp_rows], rtol=0, atol=1e-9
            )


def test_routes_and_baselines_keep_their_shape() -> None:
    road = _map()
    xy, heading, _ = drive(road, 0, 2)
    fc = Forecaster(road)
    routes = fc.routes(xy[40], float(heading[40]), CarContext(entry_arm=0))
    assert [r[0] for r in routes] == ["exit 1", "exit 2", "exit 3"]
    for _, _, p, route in routes:
        assert p == pytest.approx(1 / 3)
        assert route.shape[1] == 3 and np.allclose(route[0, :2], xy[40])
        assert np.all(np.hypot(*np.diff(route[1:, :2], axis=0).T) < fc.params.ds + 1e-9)
    st = np.vstack([_state(xy[i], float(heading[i]), 7.0, 0.1) for i in (10, 40)])
    for model in ("cv", "ctrv"):
        out = Forecaster(road, model=model).forecast(st, np.repeat(COV, 2, axis=0))
        assert [[(h.name, h.exit_arm, h.probability) for h in car] for car in out] == [
            [(model, None, 1.0)]
        ] * 2
        assert out[0][0].mean.shape == (30, 2) and out[0][0].cov.shape == (30, 2, 2)


def test_bad_match() -> None:
    road = _map()
    fc = Forecaster(road)
    with pytest.raises(ValueError, match="match"):
        fc.forecast(np.zeros((2, 5)), np.repeat(COV, 2, axis=0), match=(np.zeros(1), np.zeros(1)))
    with pytest.raises(ValueError, match="negative"):
        fc.forecast(np.zeros((1, 5)), COV, match=(np.array([-1]), np.zeros(1)))


def _ring_state(road, angle: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    """A car on the ring lane at ``angle`` (rad about the centre), driving round it at 7 m/s."""
    r = road.ring_lane_radii[0]
    xy = road.centre + r * np.array([math.cos(angle), math.sin(angle)])
    return _state(xy, angle + math.pi / 2, 7.0, 7.0 / r)


def test_ring_hypotheses_follow_the_entry_arm_and_the_exits_passed() -> None:
    """The documented rule, by hand: no U-turns, 1 / (n_arms - 1 - passed) otherwise.

    ``_map()``'s arms sorted by angle: 0 at -1.58 rad, 1 at 0, 2 at 1.6, 3 at 3.1. A car
    at 0.8 rad going round (counter-clockwise) meets arm 2's exit next, 10 m ahead (no
    CHAMP evidence given). A car from arm 1 has passed no exit there, from arm 0 one
    (arm 1's), from arm 3 two (0 and 1), and from arm 2 it is back at its own arm.
    """
    road = _map()
    n_arms = 4
    cases = [
        # (entry arm, exits passed) -> P(leave at arm 2)
        (CarContext(entry_arm=1, exits_passed=0), 1 / (n_arms - 1 - 0)),  # 1/3
        (CarContext(entry_arm=0, exits_passed=1), 1 / (n_arms - 1 - 1)),  # 1/2
        (CarContext(entry_arm=3, exits_passed=2), 1 / (n_arms - 1 - 2)),  # 1: last one
        (CarContext(entry_arm=2, exits_passed=3), 0.0),  # its own arm: no U-turn
        (CarContext(entry_arm=2, exits_passed=0), 0.0),  # its own arm, whatever passed
        (CarContext(), 1 / (n_arms - 1)),  # entry unknown: 1/3, exits passed unused
        (CarContext(exits_passed=2), 1 / (n_arms - 1)),  # ditto
    ]
    fc = Forecaster(road)
    st = _ring_state(road, 0.8)
    # all cars in one batch (each must get its own context) and one at a time
    batch = fc.forecast(
        np.repeat(st, len(cases), axis=0),
        np.repeat(COV, len(cases), axis=0),
        [ctx for ctx, _ in cases],
    )
    for (ctx, p_leave), hyps in zip(cases, batch, strict=True):
        for got in (hyps, fc.forecast(st, COV, [ctx])[0]):
            expected = {"exit 2": p_leave, "stay": 1.0 - p_leave}
            # a hypothesis of probability 0 is not listed at all
            expected = {k: v for k, v in expected.items() if v > 0}
            assert {h.name: h.probability for h in got} == pytest.approx(expected), ctx
            assert [h.exit_arm for h in got if h.name != "stay"] == [2] * (p_leave > 0)
            assert [h.probability for h in got] == sorted(expected.values(), reverse=True)
        # routes() lists the same before normalisation (which changes nothing here)
        routes = fc.routes(st[0, :2], float(st[0, 2]), ctx)
        assert {name: p for name, _, p, _ in routes} == pytest.approx(expected), ctx


def test_an_approach_uses_the_entry_arm_from_the_context() -> None:
    road = _map()
    xy, heading, _ = drive(road, 0, 2)
    st = _state(xy[40], float(heading[40]), 7.0)  # on arm 0's approach
    fc = Forecaster(road)
    # unknown entry: the approach's own arm (0) is left out, the other three get 1/3 each
    for ctx in (CarContext(), CarContext(entry_arm=0, exits_passed=2)):
        hyps = fc.forecast(st, COV, [ctx])[0]
        assert {h.exit_arm: h.probability for h in hyps} == pytest.approx(
            {1: 1 / 3, 2: 1 / 3, 3: 1 / 3}
        )
    # an entry arm given is the one left out (here the context's arm 2, not the lane's)
    hyps = fc.forecast(st, COV, [CarContext(entry_arm=2)])[0]
    assert {h.exit_arm: h.probability for h in hyps} == pytest.approx(
        {0: 1 / 3, 1: 1 / 3, 3: 1 / 3}
    )


def _straight_approach() -> tuple[np.ndarray, float]:
    """A car on ``_map()``'s arm-1 approach (y = -18.25, driving towards -x), 65 m out."""
    road = _map()
    lane = road.lane("a1_in_0")
    assert np.allclose(lane.shape[:, 1], -18.25) and lane.shape[0, 0] > lane.shape[-1, 0]
    return np.array([150.0, -18.25]), math.pi


def test_forecast_spread_adds_the_state_uncertainty_by_hand() -> None:
    """A straight lane at constant speed: x(t) = x0 - v t, so var x(t) = P_xx + t^2 P_vv.

    Plus the future-acceleration term (accel_std t^2 / 2)^2 along the lane and
    lateral_std^2 min(t, 1) across it (the class docstring). The symmetric sigma points
    (x -+ 2 sqrt(P_xx), v -+ 2 sqrt(P_vv), weight 1/8 each, n = 4 policy dimensions)
    give the linear model's variance exactly: 2 (1/8) (2 sqrt(P_xx))^2 = P_xx, and
    2 (1/8) (2 t sqrt(P_vv))^2 = t^2 P_vv.
    """
    road = _map()
    xy, heading = _straight_approach()
    prm = ForecastParams()
    fc = Forecaster(road, prm)
    t = prm.dt * np.arange(1, prm.steps + 1)  # 0.1 .. 3.0 s
    along = (0.5 * prm.accel_std * t**2) ** 2  # at 3 s: (0.5 * 1 * 9)^2 = 20.25
    across = prm.lateral_std**2 * np.minimum(t, 1.0)  # at 3 s: 0.09
    covs = {}
    for p_xx, p_vv in [(0.0, 0.0), (0.2, 0.5), (0.8, 2.0)]:
        cov = np.zeros((1, 5, 5))
        cov[0, 0, 0], cov[0, 3, 3] = p_xx, p_vv  # no lateral, heading or yaw-rate spread
        hyps = fc.forecast(_state(xy, heading, 7.0), cov)[0]
        assert sorted(h.exit_arm for h in hyps) == [0, 2, 3]  # every exit but its own
        for h in hyps:  # 65 m before the ring, all three follow the same lane
            np.testing.assert_allclose(h.mean[:, 0], xy[0] - 7.0 * t, atol=1e-6)
            np.testing.assert_allclose(h.mean[:, 1], xy[1], atol=1e-6)
            np.testing.assert_allclose(h.cov[:, 0, 0], p_xx + t**2 * p_vv + along, atol=1e-6)
            np.testing.assert_allclose(h.cov[:, 1, 1], across, atol=1e-6)
            np.testing.assert_allclose(h.cov[:, 0, 1], 0.0, atol=1e-6)
            np.testing.assert_allclose(h.cov[:, 1, 0], 0.0, atol=1e-6)
        covs[p_xx, p_vv] = hyps[0].cov
    # at 3 s: 20.25; 0.2 + 9 * 0.5 + 20.25 = 24.95; 0.8 + 9 * 2 + 20.25 = 39.05
    assert [c[-1, 0, 0] for c in covs.values()] == pytest.approx([20.25, 24.95, 39.05])
    assert covs[0.0, 0.0][-1, 0, 0] < covs[0.2, 0.5][-1, 0, 0] < covs[0.8, 2.0][-1, 0, 0]


def test_constant_velocity_spread_by_hand() -> None:
    """The cv baseline, heading 0: the heading's sigma points are exact too.

    n = 5 dimensions, 11 points, the centre of weight 0 and the others 1/10; the heading
    points th -+ sqrt(5 P_thth) end at y = -+ v t sin(sqrt(5 P_thth)), so
    var y = 2 (1/10) (v t sin(sqrt(5 P_thth)))^2 and their x falls short by
    v t (1 - cos(sqrt(5 P_thth))), which moves the mean and adds to var x.
    """
    p_xx, p_yy, p_th, p_vv = 0.3, 0.1, 1e-4, 0.4
    cov = np.diag([p_xx, p_yy, p_th, p_vv, 0.0])[None]
    v = 7.0
    prm = ForecastParams()
    hyp = Forecaster(_map(), prm, model="cv").forecast(_state(np.zeros(2), 0.0, v), cov)[0][0]
    t = prm.dt * np.arange(1, prm.steps + 1)
    a = math.sqrt(5 * p_th)  # 0.0223607 rad
    short = v * t * (1 - math.cos(a))  # the two heading points' x, behind v t
    mean_x = v * t - 2 * short / 10
    # var x: 2/10 (sqrt(5 P_xx))^2 = P_xx; 2/10 (t sqrt(5 P_vv))^2 = t^2 P_vv; and the
    # heading points at -short against the 8 others at 0 (each about the mean)
    dev = np.array([-short + 2 * short / 10, 2 * short / 10])  # heading pts, the rest
    var_heading_x = 2 / 10 * dev[0] ** 2 + 8 / 10 * dev[1] ** 2
    np.testing.assert_allclose(hyp.mean[:, 0], mean_x, atol=1e-9)
    np.testing.assert_allclose(hyp.mean[:, 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(
        hyp.cov[:, 0, 0],
        p_xx + t**2 * p_vv + var_heading_x + (0.5 * prm.accel_std * t**2) ** 2,
        atol=1e-9,
    )
    # at 3 s: 0.1 + 0.2 (21 sin 0.0223607)^2 + 0.09 = 0.1 + 0.2 * 0.220463 + 0.09
    var_y = p_yy + 2 / 10 * (v * t * math.sin(a)) ** 2 + prm.lateral_std**2 * np.minimum(t, 1)
    assert var_y[-1] == pytest.approx(0.2340926, abs=1e-6)
    np.testing.assert_allclose(hyp.cov[:, 1, 1], var_y, atol=1e-9)
    np.testing.assert_allclose(hyp.cov[:, 0, 1], 0.0, atol=1e-9)


# ---------------------------------------------------------------------- interaction
def _point_on(road, lane_id: str, back: float) -> tuple[np.ndarray, float]:  # type: ignore[no-untyped-def]
    """The point ``back`` m before the end of a lane's centreline, and the heading there."""
    shape = road.lane(lane_id).shape
    seg = np.hypot(*np.diff(shape, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = cum[-1] - back
    x, y = np.interp(s, cum, shape[:, 0]), np.interp(s, cum, shape[:, 1])
    k = min(int(np.searchsorted(cum, s)), len(shape) - 1)
    d = shape[k] - shape[k - 1]
    return np.array([x, y]), math.atan2(d[1], d[0])


def _along_lane(road, lane_id: str, xy: np.ndarray) -> float:  # type: ignore[no-untyped-def]
    """Arc position of the point of a lane's centreline nearest to ``xy``, m."""
    shape = road.lane(lane_id).shape
    d = np.diff(shape, axis=0)
    seg = np.hypot(*d.T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.clip(np.einsum("ij,ij->i", xy - shape[:-1], d) / seg**2, 0.0, 1.0)
    near = shape[:-1] + t[:, None] * d
    k = int(np.argmin(np.hypot(*(near - xy).T)))
    return float(cum[k] + t[k] * seg[k])


def _behind_a_stopped_car(road, back: float, speed: float):  # type: ignore[no-untyped-def]
    """States and covariances of a car stopped 5 m before the end of ``a0_in_0`` and a car
    ``back`` m before that end at ``speed`` m/s; and the follower's start."""
    lead_xy, h = _point_on(road, "a0_in_0", 5.0)
    foll_xy, _ = _point_on(road, "a0_in_0", back)
    states = np.vstack([_state(lead_xy, h, 0.0), _state(foll_xy, h, speed)])
    return states, np.repeat(COV, 2, axis=0), lead_xy, foll_xy


def test_a_car_stops_behind_a_stopped_leader_and_alone_drives_through() -> None:
    road = _map()
    lane = "a0_in_0"
    states, covs, lead_xy, foll_xy = _behind_a_stopped_car(road, 25.0, 8.0)
    prm = ForecastParams()
    (with_leader,) = Forecaster(road, prm).forecast(states, covs, targets=np.array([1]))
    (alone,) = Forecaster(road, prm).forecast(states[1:], covs[1:])
    end = _along_lane(road, lane, with_leader[0].mean[-1])
    # 20 m apart: IDM stops the follower about min_gap behind the leader's rear bumper
    lead_at = _along_lane(road, lane, lead_xy)
    assert end < lead_at - prm.vehicle_length - 0.5 * prm.min_gap
    assert end > lead_at - prm.vehicle_length - 2.0 * prm.min_gap  # it did close up
    # alone it would have driven 8 m/s x 3 s past the leader's place
    assert np.hypot(*(alone[0].mean[-1] - foll_xy)) > 20.0


def test_an_entering_car_yields_to_a_ring_car_that_passes_its_merge() -> None:
    road = _map()
    entry = next(c for c in road.connections if c.from_lane == "a1_in_0")
    merge = entry.to_lane  # the ring lane the entry joins
    upstream = next(
        c.from_lane for c in road.connections if c.kind == "ring_connection" and c.to_lane == merge
    )
    car_xy, car_h = _point_on(road, "a1_in_0", 10.0)  # 10 m before the yield line
    ring_xy, ring_h = _point_on(road, upstream, 8.0)
    car = _state(car_xy, car_h, 5.0)
    # the ring car entered at arm 1, so it cannot leave there: it passes the merge
    ring = _state(ring_xy, ring_h, 7.0, 7.0 / road.ring_lane_radii[0])
    fc = Forecaster(road)
    ctx = [CarContext(entry_arm=1), CarContext(entry_arm=1)]
    (yielding,) = fc.forecast(np.vstack([car, ring]), np.repeat(COV, 2, axis=0), ctx,
                              targets=np.array([0]))  # fmt: skip
    (free,) = fc.forecast(car, COV, ctx[:1])
    line = road.lane("a1_in_0").length
    half = 0.5 * fc.params.vehicle_length
    for h in yielding:  # every route stops with its front bumper at the line
        assert _along_lane(road, "a1_in_0", h.mean[-1]) + half < line + 0.5
    assert _along_lane(road, "a1_in_0", free[0].mean[-1]) >= line - 1e-6  # alone: it enters
    # the ring car leaving at arm 1 for sure (its entry unknown, the ego-style known exit)
    # is no conflict
    gone = [CarContext(entry_arm=1), CarContext(exit_arm=1)]
    (entering,) = fc.forecast(np.vstack([car, ring]), np.repeat(COV, 2, axis=0), gone,
                              targets=np.array([0]))  # fmt: skip
    np.testing.assert_allclose(entering[0].mean, free[0].mean, atol=1e-9)


def test_a_known_exit_is_the_only_route() -> None:
    road = _map()
    xy, heading, _ = drive(road, 0, 2)
    (hyps,) = Forecaster(road).forecast(
        _state(xy[40], float(heading[40]), 7.0), COV, [CarContext(entry_arm=0, exit_arm=2)]
    )
    assert [(h.exit_arm, h.probability) for h in hyps] == [(2, 1.0)]


def test_an_indicator_multiplies_the_exit_odds() -> None:
    road = _map()
    st = _ring_car(road)
    fc = Forecaster(road)
    prior = fc.forecast(st, COV, [CarContext(entry_arm=3)])[0]
    lit = fc.forecast(st, COV, [CarContext(entry_arm=3, exit_signal=4.0)])[0]
    p0 = next(h for h in prior if h.exit_arm is not None).probability
    p1 = next(h for h in lit if h.exit_arm is not None).probability
    assert p0 == pytest.approx(1 / 3)
    assert p1 == pytest.approx(2 / 3)  # odds (1/3)/(2/3) x 4 = 2


def test_targets_are_the_same_forecasts_as_the_whole_scene() -> None:
    road = _map()
    xy, heading, _ = drive(road, 0, 2)
    rows = [20, 40, 80, 140]
    states = np.vstack([_state(xy[i], float(heading[i]), 7.0) for i in rows])
    covs = np.repeat(COV, len(rows), axis=0)
    fc = Forecaster(road)
    every = fc.forecast(states, covs)
    some = fc.forecast(states, covs, targets=np.array([2, 0]))
    for got, want in zip(some, [every[2], every[0]], strict=True):
        assert [h.name for h in got] == [h.name for h in want]
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a.mean, b.mean, atol=1e-12)
    with pytest.raises(ValueError, match="target"):
        fc.forecast(states, covs, targets=np.array([4]))


def test_reach_probability_sums_the_routes_that_pass_a_lane() -> None:
    road = _map()
    fc = Forecaster(road)
    xy, h = _point_on(road, "a1_in_0", 10.0)
    lane = fc.merge_lane(_state(xy, h, 5.0)[0], CarContext(entry_arm=1, exit_arm=3))
    entry = next(c for c in road.connections if c.from_lane == "a1_in_0")
    assert lane == entry.to_lane  # the ring lane its entry joins
    up = next(
        c.from_lane for c in road.connections if c.kind == "ring_connection" and c.to_lane == lane
    )
    rxy, rh = _point_on(road, up, 8.0)  # a ring car just before arm 1's junction
    ring = _state(rxy, rh, 7.0)
    # entered at 1: cannot leave at 1, passes; entered at 0, nothing passed: leaves at 1
    # with 1 / (4 - 1 - 0); entered at 2, two exits passed: it must leave at 1
    got = [
        float(fc.reach_probability(ring, lane, [CarContext(entry_arm=e, exits_passed=k)])[0])
        for e, k in ((1, 0), (0, 0), (2, 2))
    ]
    assert got == pytest.approx([1.0, 2 / 3, 0.0])
    assert fc.reach_probability(ring, lane, within=5.0)[0] == 0.0  # 8 m away
    assert fc.merge_lane(ring[0]) is None  # on the ring: no entry ahead
    with pytest.raises(ValueError, match="no lane"):
        fc.reach_probability(ring, "nowhere")


@pytest.mark.parametrize("interaction", [True, False])
def test_a_lower_limit_binds_half_a_car_early(interaction: bool) -> None:
    from .test_stack import _road

    road = _road("paper")
    fc = Forecaster(road, ForecastParams(interaction=interaction))
    v_in, v_conn = road.lane("a0_in_0").speed, road.lane(":r0_0_0").speed
    route = fc._cached_route("a0_in_0", 2)
    ds, b = 0.5, 2.0
    drop = 144.5 if not interaction else 142.0  # first sample at/after 144.49 (- 2.5 m)
    i = round(drop / ds)
    np.testing.assert_allclose(route[i, 2], v_conn, rtol=1e-12)
    np.testing.assert_allclose(route[i - 1, 2], math.sqrt(v_conn**2 + 2 * b * ds), rtol=1e-12)
    np.testing.assert_allclose(route[i - 5, 2], math.sqrt(v_conn**2 + 2 * b * ds * 5), rtol=1e-12)
    assert route[0, 2] == v_in


def test_gaps_are_between_bumpers_of_the_cars_own_lengths() -> None:
    """A car comes to rest min_gap (2.5 m) behind the rear bumper of a stopped leader.

    The leader's centre is 5 m before the lane's end (75 m along its 80 m); the follower
    (5 m long, the default) starts 13 m behind it at 2 m/s (the map has no speed limits:
    it drives toward its own speed, and is at rest within the 5 s). Behind a 5 m car its
    centre stops at 75 - (5 + 5) / 2 - 2.5 = 67.5 m, behind a 12 m bus at
    75 - (12 + 5) / 2 - 2.5 = 64.0 m.
    """
    road = _map()
    lane = "a0_in_0"
    states, covs, _, _ = _behind_a_stopped_car(road, 18.0, 2.0)
    fc = Forecaster(road, ForecastParams(horizon=5.0))  # long enough to come to rest
    ends = []
    for bus in (None, 12.0):
        ctx = [CarContext(length=bus), CarContext()]
        (hyps,) = fc.forecast(states, covs, ctx, targets=np.array([1]))
        ends.append(_along_lane(road, lane, hyps[0].mean[-1]))
    assert ends == pytest.approx([67.5, 64.0], abs=0.1)
    with pytest.raises(ValueError, match="length"):
        fc.forecast(states, covs, [CarContext(length=0.0), CarContext()])


def test_a_long_car_keeps_its_bumpers_on_the_path_and_its_centre_inside_the_curve() -> None:
    """Both bumpers on a circle of radius r, L apart along it: the centre (the chord's
    middle) is at r cos(L / 2r) from the centre, 24.28 m for a 12 m bus on r = 25 m."""
    road = _map()
    r = road.ring_lane_radii[0]
    st = _ring_state(road, 1.75)  # 3 s round the ring before the next junction
    radii = {}
    for prm in (ForecastParams(), PREVIOUS_MODEL):
        fc = Forecaster(road, prm)
        for length in (2.0, 12.0):
            hyps = fc.forecast(st, COV, [CarContext(entry_arm=1, length=length)])[0]
            stay = next(h for h in hyps if h.name == "stay")
            radii[prm.interaction, length] = np.hypot(*(stay.mean - road.centre).T)
    for length in (2.0, 12.0):
        np.testing.assert_allclose(radii[True, length][19:], r * math.cos(length / (2 * r)),
                                   atol=0.06)  # fmt: skip
    # the model before: every car's centre on the path, whatever its length
    np.testing.assert_array_equal(radii[False, 2.0], radii[False, 12.0])


def test_a_drivers_own_speed_factor_sets_its_free_speed() -> None:
    """A free car 120 m before the paper approach's end, at its limit L = 13.89 m/s: its
    speed relaxes to f L (time constant speed_tau, at most max_accel), by hand."""
    from .test_stack import _road

    road = _road("paper")
    lane = "a0_in_0"
    limit = road.lane(lane).speed
    assert limit is not None
    xy, h = _point_on(road, lane, 120.0)
    prm = ForecastParams()
    fc = Forecaster(road, prm)
    start = _along_lane(road, lane, xy)
    for factor in (None, 1.2, 0.9):
        hyps = fc.forecast(_state(xy, h, limit), COV, [CarContext(speed_factor=factor)])[0]
        v, by_hand = limit, 0.0
        for _ in range(prm.steps):
            target = (prm.speed_factor if factor is None else factor) * limit
            v += min(max((target - v) / prm.speed_tau, -prm.max_decel), prm.max_accel) * prm.dt
            by_hand += v * prm.dt
        travelled = _along_lane(road, lane, hyps[0].mean[-1]) - start
        assert travelled == pytest.approx(by_hand, abs=0.1), factor


def _on_lane(road, lane_id: str, s: float) -> tuple[np.ndarray, float]:  # type: ignore[no-untyped-def]
    """The point ``s`` m along a lane's centreline, and the heading there."""
    return _point_on(road, lane_id, road.lane(lane_id).length - s)


def test_a_car_just_past_a_split_has_both_branches_as_hypotheses() -> None:
    """Paper: ring lane ring0_0 splits at r1 into the exit to arm 3 (:r1_1_0) and the ring
    on (:r1_2_0). Matched to the ring branch within its reach (the branches closer than
    diverge_gap = 1 m), a car is forecast from ring0_0: leave at 3 with the geometric
    prior 1 / (4 - 1 - 0), its exits passed less this junction's (the stack counted it);
    beyond the reach, it is on the ring past r1: exit 0 next, 1 / (4 - 1 - 1). Matched to
    the exit branch it leaves (the tracker moves a match off the ring only on evidence)."""
    from .test_stack import _road

    road = _road("paper")
    ring_branch, exit_branch = ":r1_2_0", ":r1_1_0"
    fc = Forecaster(road)
    index = {lid: i for i, lid in enumerate(road.lanes)}
    reach = float(fc._anchor_reach[index[ring_branch]])
    # the reach by brute force: where the ring branch gets 1 m from the exit branch's line
    dense = _densify(road.lane(exit_branch).shape)
    gap = [float(np.min(np.hypot(*(dense - _on_lane(road, ring_branch, s)[0]).T)))
           for s in (reach - 0.25, reach)]  # fmt: skip
    assert gap[0] <= 1.0 < gap[1]
    ctx = CarContext(entry_arm=2, exits_passed=1)  # as the stack counts on :r1_2_0

    def hypotheses(lane: str, s: float, prm: ForecastParams | None = None) -> dict:  # type: ignore[type-arg]
        xy, h = _on_lane(road, lane, s)
        f = Forecaster(road, prm) if prm else fc
        got = f.forecast(_state(xy, h, 7.0), COV, [ctx], match=(np.array([index[lane]]),
                                                               np.array([s])))[0]  # fmt: skip
        routes = f.routes(xy, h, ctx, match=(lane, s))
        probs = {x.name: x.probability for x in got}
        assert {n: p for n, _, p, _ in routes} == pytest.approx(probs)
        return probs

    assert hypotheses(ring_branch, 0.5) == pytest.approx({"exit 3": 1 / 3, "stay": 2 / 3})
    assert hypotheses(ring_branch, reach - 0.3) == pytest.approx({"exit 3": 1 / 3, "stay": 2 / 3})
    assert hypotheses(ring_branch, reach + 0.3) == pytest.approx({"exit 0": 0.5, "stay": 0.5})
    assert hypotheses(exit_branch, 0.5) == {"lane_keep": 1.0}
    # forecast from where it is: its first step 0.7 m on at 7 m/s, "stay" down the ring
    # branch like a car 1 m further on (past the reach: not moved back), its routes from it
    xy, h = _on_lane(road, ring_branch, 0.5)
    st = _state(xy, h, 7.0)
    match = (np.array([index[ring_branch]]), np.array([0.5]))
    moved = {x.name: x for x in fc.forecast(st, COV, [ctx], match=match)[0]}
    assert np.hypot(*(moved["stay"].mean[0] - xy)) == pytest.approx(0.7, abs=0.05)
    xy2, h2 = _on_lane(road, ring_branch, reach + 1.0)
    match2 = (np.array([index[ring_branch]]), np.array([reach + 1.0]))
    far = fc.forecast(_state(xy2, h2, 7.0), COV, [ctx], match=match2)[0]
    later = next(x for x in far if x.name == "stay")
    steps = round((reach + 0.5) / 0.7)  # where the first car is when it reaches reach + 1
    assert np.hypot(*(moved["stay"].mean[steps - 1] - xy2)) < 0.3
    assert np.hypot(*(moved["stay"].mean[-1] - later.mean[-steps - 1])) < 0.5
    for _, _, _, route in fc.routes(xy, h, ctx, match=(ring_branch, 0.5)):
        assert np.allclose(route[0, :2], xy) and np.hypot(*(route[1, :2] - xy)) <= 0.5 + 1e-9
    # the route table (merge lane, reach probability) moves it back too: it reaches the
    # exit branch's start (just behind it) with the exit's probability
    assert fc.reach_probability(st, exit_branch, [ctx], within=10.0, match=match) == \
        pytest.approx([1 / 3])  # fmt: skip
    off = ForecastParams(diverge_gap=0.0)
    assert hypotheses(ring_branch, 0.5, off) == pytest.approx({"exit 0": 0.5, "stay": 0.5})
    with pytest.raises(ValueError, match="diverge_gap"):
        ForecastParams(diverge_gap=-1.0)


def _densify(shape: np.ndarray, step: float = 0.01) -> np.ndarray:
    seg = np.hypot(*np.diff(shape, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(0.0, cum[-1], step)
    return np.column_stack([np.interp(s, cum, shape[:, 0]), np.interp(s, cum, shape[:, 1])])


def test_a_leader_drives_at_its_own_factor_in_the_scene() -> None:
    """A fast driver (factor 1.2) 20 m behind a slow one (0.7) on the paper approach, both
    at the limit: the scene pass drives the leader toward 0.7 L, so the follower closes up
    and is held back; behind a leader of factor 1 it is held back less."""
    from .test_stack import _road

    road = _road("paper")
    lane = "a0_in_0"
    limit = road.lane(lane).speed
    assert limit is not None
    lead_xy, h = _point_on(road, lane, 100.0)
    foll_xy, _ = _point_on(road, lane, 120.0)
    states = np.vstack([_state(lead_xy, h, limit), _state(foll_xy, h, limit)])
    covs = np.repeat(COV, 2, axis=0)
    fc = Forecaster(road)
    ends = {}
    for lead in (0.7, 1.0):
        ctx = [CarContext(speed_factor=lead), CarContext(speed_factor=1.2)]
        (hyps,) = fc.forecast(states, covs, ctx, targets=np.array([1]))
        ends[lead] = _along_lane(road, lane, hyps[0].mean[-1])
    assert ends[0.7] < ends[1.0] - 1.0


def test_without_speed_limits_a_car_behind_a_far_leader_keeps_its_speed() -> None:
    """The synthetic map has no limits (as lanelet2 maps often do not): a car 40 m behind
    a leader at its own speed keeps 7 m/s (21 m in 3 s); IDM's interaction term alone is
    +max_accel at that gap, and it used to push the car to 2.5 m/s^2 (about 10 m more)."""
    road = _map()
    lane = "a0_in_0"
    assert road.lane(lane).speed is None
    lead_xy, h = _point_on(road, lane, 30.0)
    foll_xy, _ = _point_on(road, lane, 70.0)
    states = np.vstack([_state(lead_xy, h, 7.0), _state(foll_xy, h, 7.0)])
    (hyps,) = Forecaster(road).forecast(states, np.repeat(COV, 2, axis=0), targets=np.array([1]))
    travelled = _along_lane(road, lane, hyps[0].mean[-1]) - _along_lane(road, lane, foll_xy)
    assert travelled == pytest.approx(21.0, abs=0.3)
    # the scene pass too: a car 8 m behind that one brakes for it; whether the leader has
    # a far leader of its own changes nothing (it keeps its speed either way)
    tail_xy, _ = _point_on(road, lane, 78.0)
    three = np.vstack([states, _state(tail_xy, h, 7.0)])
    covs = np.repeat(COV, 3, axis=0)
    fc = Forecaster(road)
    (with_far,) = fc.forecast(three, covs, targets=np.array([2]))
    (without,) = fc.forecast(three[1:], covs[1:], targets=np.array([1]))
    np.testing.assert_allclose(with_far[0].mean, without[0].mean, atol=1e-9)
