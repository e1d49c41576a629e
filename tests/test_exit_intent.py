import numpy as np
import pytest

from predictor.exit_intent import ExitIntentModel, ExitSample, exit_samples, geometric_prior
from predictor.roadmap import load_sumo_net
from roundabout_env.recorder import record
from roundabout_env.scenarios import get_scenario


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
