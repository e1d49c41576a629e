import numpy as np
import pytest

from predictor.exit_intent import ExitIntentModel, ExitSample, exit_samples, geometric_prior
from predictor.roadmap import load_sumo_net
from roundabout_env.recorder import record
from roundabout_env.scenarios import get_scenario

from .test_champ import _map


def test_geometric_prior_without_u_turns() -> None:
    assert geometric_prior(4, 0, 1, passed=0) == pytest.approx(1 / 3)
    assert geometric_prior(4, 0, 2, passed=1) == pytest.approx(1 / 2)
    assert geometric_prior(4, 0, 3, passed=2) == 1.0
    assert geometric_prior(4, 0, 0, passed=3) == 0.0  # its own arm
    assert geometric_prior(3, None, 1, passed=0) == pytest.approx(1 / 2)


def _sample(left: bool, accel: float, prior: float = 0.5) -> ExitSample:
    return ExitSample("t", 0, 1, prior, np.array([accel, 1.0, 0.0]), left)


def test_model_learns_the_evidence_and_keeps_certain_priors() -> None:
    rng = np.random.default_rng(0)
    train = [_sample(True, rng.normal(-1.0, 0.3)) for _ in range(200)]
    train += [_sample(False, rng.normal(0.5, 0.3)) for _ in range(200)]
    model = ExitIntentModel().fit(train)
    assert model.means_[1, 0] == pytest.approx(-1.0, abs=0.1)
    p = model.predict_proba([_sample(True, -1.0), _sample(False, 0.5)])
    assert p[0] > 0.9 and p[1] < 0.1
    certain = model.predict_proba([_sample(True, 0.5, prior=1.0), _sample(False, -1.0, prior=0.0)])
    assert list(certain) == [1.0, 0.0]
    # CHAMP's merge posterior near the connection moves the answer the right way
    assert ExitIntentModel.combine(0.5, 0.9) == pytest.approx(0.9)
    assert ExitIntentModel.combine(0.3, 0.5) == pytest.approx(0.3)


def test_model_errors() -> None:
    with pytest.raises(ValueError, match="not fitted"):
        ExitIntentModel().predict_proba([_sample(True, 0.0)])
    with pytest.raises(ValueError, match="left and that stayed"):
        ExitIntentModel().fit([_sample(True, 0.0), _sample(True, 1.0)])


def test_exit_samples_from_a_recording_follow_the_ground_truth() -> None:
    sc = get_scenario("paper")
    road = load_sumo_net(sc.net_file)
    tracks = record(sc, 150, seed=4, road=road)
    state = np.column_stack([tracks.x, tracks.y, tracks.heading, tracks.speed, tracks.yaw_rate])
    samples = exit_samples(tracks, road, state)
    assert len(samples) > 20
    groups = dict(tracks.groups())
    for s in samples:
        rows = groups[s.track_id]
        later = [str(tracks.lane_id[r]) for r in rows if r > s.row]
        kinds = [road.lane(lid).kind for lid in later[:25]]
        assert kinds[0] in ("ring", "ring_connection")
        assert s.left == ("exit_connection" in kinds)
        assert 0.0 <= s.prior <= 1.0
    # every car that left was predicted with a geometric prior above zero
    assert all(s.prior > 0 for s in samples if s.left)


def test_exits_passed_counts_each_ring_junction_once() -> None:
    from predictor.exit_intent import exits_passed

    kinds = ["approach", "entry_connection", "ring", "ring_connection", "ring_connection",
             "ring", "ring_connection", "ring", "exit_connection"]  # fmt: skip
    assert exits_passed(kinds) == 2
    assert exits_passed(kinds[:4]) == 1
    assert exits_passed([]) == 0


def _ring_track(
    tid: str, lanes: list[tuple[str, int]], speed: np.ndarray, radius: np.ndarray
) -> dict[str, np.ndarray]:
    """Rows of one car, 0.1 s apart, on ``lanes`` (id, rows) of ``tests.test_champ._map()``.

    ``speed`` and ``radius`` (distance from the ring's centre) are per row; the car sits
    at 0.05 rad more per row round the centre (50, -20).
    """
    lane_ids = [lid for lid, count in lanes for _ in range(count)]
    n = len(lane_ids)
    assert len(speed) == n and len(radius) == n
    angle = 0.05 * np.arange(n)
    return {
        "track_id": np.full(n, tid),
        "time": 0.1 * np.arange(n),
        "x": 50.0 + radius * np.cos(angle),
        "y": -20.0 + radius * np.sin(angle),
        "heading": angle + np.pi / 2,
        "speed": np.asarray(speed, dtype=np.float64),
        "yaw_rate": np.zeros(n),
        "lane_id": np.array(lane_ids),
    }


def _table(*cars: dict[str, np.ndarray]):  # type: ignore[no-untyped-def]
    from predictor.tracks import Tracks

    cols = {k: np.concatenate([c[k] for c in cars]) for k in cars[0]}
    tracks = Tracks(**cols)
    state = np.column_stack([tracks.x, tracks.y, tracks.heading, tracks.speed, tracks.yaw_rate])
    return tracks, state


# from arm 1 round the ring, through arm 2's junction, out at arm 3 (75 rows)
LEAVER_LANES = [("a1_in_0", 5), (":r1_entry_0", 3), ("ring1_0", 22), (":r2_ring_0", 10),
                ("ring2_0", 20), (":r3_exit_0", 10), ("a3_out_0", 5)]  # fmt: skip
# from arm 0 through arm 1's and arm 2's junctions (the track ends in the second; 67 rows)
STAYER_LANES = [("a0_in_0", 5), (":r0_entry_0", 3), ("ring0_0", 22), (":r1_ring_0", 10),
                ("ring1_0", 22), (":r2_ring_0", 5)]  # fmt: skip


def _leaver_speed() -> np.ndarray:
    i = np.arange(75, dtype=np.float64)
    v = np.full(75, 8.0)  # rows 0..10
    v[11:21] = 8.0 + 0.05 * (i[11:21] - 10)  # 8.05 .. 8.5
    v[21:41] = 8.5
    v[41:51] = 8.5 - 0.1 * (i[41:51] - 40)  # 8.4 .. 7.5
    v[51:] = 7.5
    return v


def test_exit_samples_features_by_hand() -> None:
    """Two cars built by hand; every sample's features worked out from the rows.

    Junction reached at row 30 (arm 2's ring connection) and row 60 (arm 3's exit) of the
    leaver: decision rows 1 s = 10 rows earlier, 20 and 50, acceleration over the second
    before (rows 10 -> 20 and 40 -> 50). Typical ring speed: the median over the rows on
    ``ring`` lanes of both cars: the stayer's 44 ring rows are all at 8 m/s, the
    leaver's 42 have 14 below 8 m/s (rows 46..59) and 4 at 8 m/s (rows 8..10 and 45):
    of 86 values the 43rd and 44th (sorted) are 8.0 -> median 8 (the mean would be 8.03).
    """
    road = _map()
    assert road.ring_lane_radii[0] == pytest.approx(25.0)
    r_leave = np.full(75, 25.0)
    r_leave[20], r_leave[50] = 25.4, 26.1  # drifting outwards before each decision...
    leaver = _ring_track("leaver", LEAVER_LANES, _leaver_speed(), r_leave)
    stayer = _ring_track("stayer", STAYER_LANES, np.full(67, 8.0), np.full(67, 25.0))
    tracks, state = _table(leaver, stayer)
    samples = exit_samples(tracks, road, state)
    got = [(s.track_id, s.row, s.arm, s.left) for s in samples]
    assert got == [
        ("leaver", 20, 2, False),  # through arm 2's junction
        ("leaver", 50, 3, True),  # out at arm 3: the last sample of this car
        ("stayer", 75 + 20, 1, False),  # its junctions at its rows 30 and 62
        ("stayer", 75 + 52, 2, False),
    ]
    # geometric prior 1 / (4 arms - 1 - exits passed): entered at 1, passed 0 then 1;
    # entered at 0, passed 0 then 1
    assert [s.prior for s in samples] == pytest.approx([1 / 3, 1 / 2, 1 / 3, 1 / 2])
    expected = [
        # acceleration v(20) - v(10) = 8.5 - 8.0; speed 8.5 / 8; lateral 25.4 - 25
        [0.5, 8.5 / 8.0, 0.4],
        # v(50) - v(40) = 7.5 - 8.5; 7.5 / 8; 26.1 - 25
        [-1.0, 7.5 / 8.0, 1.1],
        # constant speed on the lane's circle
        [0.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ]
    np.testing.assert_allclose([s.features for s in samples], expected, atol=1e-9)


def test_a_model_trained_on_exit_samples_separates_leaving_from_staying() -> None:
    """Leavers slow down and drift out in the 2 s before the junction; stayers don't."""
    road = _map()
    rng = np.random.default_rng(1)
    n = 44  # rows: approach 5, entry 3, ring1_0 22, then arm 2's junction 9, 5 more
    lanes = {
        True: [("a1_in_0", 5), (":r1_entry_0", 3), ("ring1_0", 22), (":r2_exit_0", 9),
               ("a2_out_0", 5)],
        False: [("a1_in_0", 5), (":r1_entry_0", 3), ("ring1_0", 22), (":r2_ring_0", 9),
                ("ring2_0", 5)],
    }  # fmt: skip
    cars = []
    for k in range(12):
        leave = k % 2 == 0
        i = np.arange(n, dtype=np.float64)
        ramp = np.clip((i - 10) / 20, 0.0, 1.0)  # 0 until row 10, 1 from the junction on
        v = 8.0 + rng.normal(0, 0.05, n)
        r = 25.0 + rng.normal(0, 0.05, n)
        if leave:
            v -= rng.uniform(1.0, 2.0) * ramp
            r += rng.uniform(0.5, 1.0) * ramp
        cars.append(_ring_track(f"car{k}", lanes[leave], v, r))
    tracks, state = _table(*cars)
    samples = exit_samples(tracks, road, state)
    assert [s.left for s in samples] == [k % 2 == 0 for k in range(12)]
    assert all(s.prior == pytest.approx(1 / 3) for s in samples)  # entered at 1, none passed
    leavers = np.array([s.features for s in samples if s.left])
    stayers = np.array([s.features for s in samples if not s.left])
    # the leavers' decision rows (20) have slowed down and moved out, the stayers' not
    assert np.all(leavers[:, 0] < -0.3) and np.all(np.abs(stayers[:, 0]) < 0.3)
    assert np.all(leavers[:, 2] > 0.2) and np.all(np.abs(stayers[:, 2]) < 0.2)
    model = ExitIntentModel().fit(samples)
    p = model.predict_proba(samples, use_prior=False)
    left = np.array([s.left for s in samples])
    assert np.all(p[left] > 0.9) and np.all(p[~left] < 0.1)
    # with the prior of 1/3 the evidence still decides
    p = model.predict_proba(samples)
    assert np.all(p[left] > 0.5) and np.all(p[~left] < 0.5)


def test_a_junction_passed_without_a_sample_still_counts_as_passed() -> None:
    """From arm 0, only 0.5 s on the ring before arm 1's junction: too little history for a
    sample there, but the car has passed that exit, so at arm 2 its prior is
    1 / (4 - 1 - 1) = 1/2, not the 1/3 of a car that passed none."""
    lanes = [("a0_in_0", 5), (":r0_entry_0", 3), ("ring0_0", 5), (":r1_ring_0", 10),
             ("ring1_0", 22), (":r2_ring_0", 5)]  # fmt: skip
    n = sum(count for _, count in lanes)
    tracks, state = _table(_ring_track("c", lanes, np.full(n, 8.0), np.full(n, 25.0)))
    samples = exit_samples(tracks, _map(), state)
    assert [(s.arm, s.left) for s in samples] == [(2, False)]
    assert samples[0].prior == pytest.approx(0.5)


def test_exit_sample_acceleration_is_over_the_whole_gap() -> None:
    """At dt = 0.3 s the speed change is taken round(1 / 0.3) = 3 rows = 0.9 s before the
    decision row: a car gaining 0.3 m/s per row accelerates at 0.3 / 0.3 = 1 m/s^2."""
    lanes = [("a1_in_0", 2), (":r1_entry_0", 1), ("ring1_0", 8), (":r2_ring_0", 4)]
    n = sum(count for _, count in lanes)
    car = _ring_track("c", lanes, 8.0 + 0.3 * np.arange(n), np.full(n, 25.0))
    car["time"] = 0.3 * np.arange(n)
    tracks, state = _table(car)
    samples = exit_samples(tracks, _map(), state)
    assert len(samples) == 1
    assert samples[0].features[0] == pytest.approx(1.0)


def test_exit_samples_weigh_the_indicator_of_the_window_before_the_decision() -> None:
    """The leaver shows right from row 41 on (ring2_0, before its exit at row 60).

    Its decision rows are 20 and 50; the 1 s window ends at each: rows 11..20 (all dark,
    on ring1_0) and 41..50 (all right, on ring2_0). With compliance 0.5, miss 0.2 and
    false 0.02: 10 dark frames give 0.5 + 0.5 (0.2 / 0.98)^10, 10 lit ones
    0.5 (0.8 / 0.02)^10 + 0.5, capped at 100.
    """
    import dataclasses

    from predictor.indicators import IndicatorModel

    road = _map()
    leaver = _ring_track("leaver", LEAVER_LANES, _leaver_speed(), np.full(75, 25.0))
    tracks, state = _table(leaver)
    codes = np.zeros(len(tracks), dtype=np.int8)
    codes[41:60] = 1
    tracks = dataclasses.replace(tracks, indicator=codes)
    model = IndicatorModel()
    samples = exit_samples(tracks, road, state, indicator_model=model)
    assert [s.row for s in samples] == [20, 50]
    ratios = [s.indicator_ratio for s in samples]
    assert ratios == pytest.approx([0.5 + 0.5 * (0.2 / 0.98) ** 10, 100.0])
    # the ratio multiplies the odds of the model's answer (a model whose motion evidence is
    # even, so its answer without indicators is the prior: 1/3 and 1/2)
    fitted = ExitIntentModel().fit([_sample(True, 0.0), _sample(False, 0.0)])
    plain = exit_samples(tracks, road, state)
    assert [s.indicator_ratio for s in plain] == [1.0, 1.0]
    odds = lambda p: p / (1 - p)  # noqa: E731
    for with_ind, without, ratio in zip(
        fitted.predict_proba(samples), fitted.predict_proba(plain), ratios, strict=True
    ):
        assert odds(with_ind) == pytest.approx(odds(without) * ratio, rel=1e-9)
    assert fitted.predict_proba(plain) == pytest.approx([1 / 3, 1 / 2])
