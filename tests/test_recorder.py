import numpy as np
import pytest

from predictor.roadmap import load_sumo_net
from roundabout_env.recorder import (
    PASSAGE_SEQUENCE,
    RecordingError,
    complete_passages,
    policy_sequence,
    record,
)
from roundabout_env.scenarios import get_scenario, scenario_names


@pytest.fixture(scope="module")
def paper_600():  # type: ignore[no-untyped-def]
    sc = get_scenario("paper")
    road = load_sumo_net(sc.net_file)
    return record(sc, 600, seed=1, road=road), road


def test_ten_minutes_of_the_paper_scenario_give_over_100_labelled_passages(paper_600) -> None:  # type: ignore[no-untyped-def]
    tracks, road = paper_600
    passages = complete_passages(tracks, road, end_time=600)
    assert len(passages) >= 100
    groups = dict(tracks.groups())
    for tid in passages:
        assert policy_sequence(tracks.policy[groups[tid]]) == PASSAGE_SEQUENCE, tid


def test_columns_units_and_ordering(paper_600) -> None:  # type: ignore[no-untyped-def]
    tracks, road = paper_600
    assert tracks.columns() == [
        "track_id",
        "time",
        "x",
        "y",
        "heading",
        "speed",
        "yaw_rate",
        "lane_id",
        "policy",
    ]
    assert np.all((tracks.heading > -np.pi) & (tracks.heading <= np.pi))
    assert tracks.time_step() == pytest.approx(0.1)
    assert np.all(tracks.speed >= 0) and np.max(tracks.speed) < 20
    # yaw rate matches the heading's rate of change, and is about v / R on the ring
    groups = dict(tracks.groups())
    on_ring = np.array([road.lane(str(lane)).kind == "ring" for lane in tracks.lane_id])
    moving = on_ring & (tracks.speed > 3)
    expected = tracks.speed[moving] / road.ring_radius
    assert np.median(np.abs(tracks.yaw_rate[moving] - expected) / expected) < 0.05
    # track ids are integers in order of first appearance
    ids = tracks.track_ids()
    first = [tracks.time[groups[t][0]] for t in ids]
    assert ids == [str(i) for i in range(len(ids))]
    assert first == sorted(first)
    # rows are ordered by track, then time
    for idx in groups.values():
        assert np.all(np.diff(tracks.time[idx]) > 0)


def test_merges_are_short_and_only_at_the_junctions(paper_600) -> None:  # type: ignore[no-untyped-def]
    tracks, road = paper_600
    merge = tracks.policy == "merge"
    r, _ = road.polar(np.column_stack([tracks.x[merge], tracks.y[merge]]))
    assert np.all(np.abs(r - road.ring_radius) < 15.0)
    kinds = {road.lane(str(lane)).kind for lane in tracks.lane_id[merge]}
    assert kinds == {"entry_connection", "exit_connection"}


@pytest.mark.parametrize("name", [n for n in scenario_names() if n != "paper"])
def test_other_scenarios_give_the_same_label_sequence(name: str) -> None:
    sc = get_scenario(name)
    road = load_sumo_net(sc.net_file)
    tracks = record(sc, 150, seed=2, road=road)
    passages = complete_passages(tracks, road, end_time=150)
    assert len(passages) >= 10
    groups = dict(tracks.groups())
    for tid in passages:
        assert policy_sequence(tracks.policy[groups[tid]]) == PASSAGE_SEQUENCE


def test_same_seed_same_table_other_seed_other_traffic() -> None:
    sc = get_scenario("three-arm")
    a, b, c = (record(sc, 120, seed=s) for s in (7, 7, 8))
    for col in ("track_id", "time", "x", "y", "heading", "speed", "lane_id"):
        np.testing.assert_array_equal(a.column(col), b.column(col))
    assert len(a) != len(c) or not np.array_equal(a.x, c.x)


def test_density_changes_the_traffic() -> None:
    sc = get_scenario("paper")
    light = record(sc, 300, seed=3, density="light")
    dense = record(sc, 300, seed=3, density="dense")
    assert len(dense.track_ids()) > 1.8 * len(light.track_ids())


def test_bad_arguments() -> None:
    sc = get_scenario("paper")
    for bad in (0, -5, float("nan"), float("inf")):
        with pytest.raises(RecordingError, match="seconds"):  # a ValueError too
            record(sc, bad, seed=1)


def test_an_unshipped_geometry_built_from_a_spec_is_labelled_from_its_topology(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from roundabout_env.scenarios import Scenario
    from roundabout_env.scenarios.build import RoundaboutSpec, build_scenario

    spec = RoundaboutSpec("five", "test", radius=33.0, arm_angles=(20.0, 95.0, 170.0, 230.0, 310.0),
                          approach_length=90.0)  # fmt: skip
    build_scenario(spec, tmp_path)
    sc = Scenario.from_net(tmp_path / "five.net.xml", tmp_path / "five.dense.rou.xml")
    road = load_sumo_net(sc.net_file)
    assert len(road.arms) == 5 and road.ring_radius == pytest.approx(33.0, abs=0.05)
    tracks = record(sc, 150, seed=5, road=road)
    passages = complete_passages(tracks, road, end_time=150)
    assert len(passages) >= 15
    groups = dict(tracks.groups())
    for tid in passages:
        assert policy_sequence(tracks.policy[groups[tid]]) == PASSAGE_SEQUENCE


def _next_kind(road, lanes, j: int) -> str:  # type: ignore[no-untyped-def]
    """The kind of the first lane after row ``j``'s that the track drives, or 'end'."""
    later = [lane for lane in lanes[j:] if lane != lanes[j]]
    return road.lane(str(later[0])).kind if later else "end"


def test_ring_cars_show_right_before_their_exit_and_nothing_before_the_next_ring_edge() -> None:
    sc = get_scenario("paper")
    road = load_sumo_net(sc.net_file)
    tracks = record(sc, 150, seed=1, road=road, indicator=True)
    assert tracks.columns()[-1] == "indicator" and tracks.indicator is not None
    before_exit, staying, exit_rows = [], [], []
    for _, idx in tracks.groups():
        lanes = tracks.lane_id[idx]
        for j, row in enumerate(idx):
            kind = road.lane(str(lanes[j])).kind
            if kind == "ring":
                nxt = _next_kind(road, lanes, j)
                if nxt == "exit_connection":
                    before_exit.append(tracks.indicator[row])
                elif nxt == "ring_connection":
                    staying.append(tracks.indicator[row])
            elif kind == "exit":
                exit_rows.append(tracks.indicator[row])
    assert len(before_exit) > 500 and len(staying) > 500 and len(exit_rows) > 500
    # SUMO's right blinker all along the ring edge before the exit, none before the next
    # ring edge, none once out on the exit
    assert np.all(np.array(before_exit) == 1)
    assert np.all(np.array(staying) == 0)
    assert np.all(np.array(exit_rows) == 0)
    # the other columns are those of a recording without indicators
    plain = record(sc, 150, seed=1, road=road)
    assert plain.indicator is None
    for col in plain.columns():
        np.testing.assert_array_equal(tracks.column(col), plain.column(col))


def test_a_recording_with_indicators_round_trips_through_its_csv(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from predictor.tracks import read_tracks, write_tracks

    tracks = record(get_scenario("three-arm"), 60, seed=4, indicator=True)
    write_tracks(tracks, tmp_path / "t.csv")
    header = (tmp_path / "t.csv").read_text().splitlines()[0]
    assert header == "track_id,time,x,y,heading,speed,yaw_rate,lane_id,policy,indicator"
    back = read_tracks(tmp_path / "t.csv")
    assert back.indicator is not None and tracks.indicator is not None
    np.testing.assert_array_equal(back.indicator, tracks.indicator)
    assert {0, 1} <= set(np.unique(back.indicator).tolist())
