import itertools
import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from predictor.roadmap import (
    ARM_ANGLE_TOLERANCE,
    RoadMap,
    RoadMapError,
    fit_circle,
    load_json_map,
    load_map,
    load_sumo_net,
    save_json_map,
    synthesize_map,
    wrap_arm_angle,
)
from roundabout_env.scenarios import get_scenario
from roundabout_env.scenarios.build import SPECS, RoundaboutSpec, build_scenario
from roundabout_env.sumo_home import sumo_binary


def _circ_diff(a: float, b: float) -> float:
    return abs(math.atan2(math.sin(a - b), math.cos(a - b)))


@pytest.mark.parametrize("name", list(SPECS))
def test_sumo_net_geometry_matches_the_scenario_spec(name: str) -> None:
    spec = SPECS[name]
    road = load_sumo_net(get_scenario(name).net_file)
    assert road.ring_radius == pytest.approx(spec.radius, abs=0.05)
    assert len(road.ring_lane_radii) == spec.ring_lanes
    assert road.lane_width == pytest.approx(spec.lane_width)
    assert len(road.arms) == len(spec.arm_angles)
    for want in spec.arm_angles:
        nearest = min(_circ_diff(a.angle, math.radians(want)) for a in road.arms)
        assert nearest < math.radians(0.5)
    for arm in road.arms:
        assert arm.approach_edges and arm.exit_edges
    # ring nodes lie on the fitted circle: every ring lane point is about one radius away
    for lane in road.lanes.values():
        if lane.kind == "ring":
            r = np.hypot(*(lane.shape - road.centre).T)
            assert np.all(np.abs(r - road.ring_radius) < spec.ring_lanes * spec.lane_width)


@pytest.mark.parametrize("name", list(SPECS))
def test_every_junction_lane_is_classified_from_topology(name: str) -> None:
    road = load_sumo_net(get_scenario(name).net_file)
    internal = [lane for lane in road.lanes.values() if lane.edge.startswith(":")]
    assert internal and all(lane.kind != "other" for lane in internal)
    for conn in road.connections:
        src, dst = road.lane(conn.from_lane), road.lane(conn.to_lane)
        expected = {
            ("approach", "ring"): "entry_connection",
            ("ring", "exit"): "exit_connection",
            ("ring", "ring"): "ring_connection",
        }[(src.kind, dst.kind)]
        assert conn.kind == expected
        assert conn.via, "every connection of these nets goes through a junction lane"
        for v in conn.via:
            assert road.lane(v).kind == expected
            want = "merge" if expected != "ring_connection" else "lane_keep"
            assert road.policy_of_lane(v) == want
    for lane in road.lanes.values():
        if not lane.edge.startswith(":"):
            assert lane.policy == "lane_keep"


@pytest.mark.parametrize("name", list(SPECS))
def test_od_routes_enter_the_ring_and_leave_by_another_arm(name: str) -> None:
    road = load_sumo_net(get_scenario(name).net_file)
    routes = road.od_routes()
    n = len(road.arms)
    assert len(routes) == n * (n - 1)
    ring = set(road.ring_edges)
    for (o, d), edges in routes.items():
        assert o != d
        assert edges[0] in road.arms[o].approach_edges
        assert edges[-1] in road.arms[d].exit_edges
        assert edges[1:-1] and set(edges[1:-1]) <= ring
        for a, b in itertools.pairwise(edges):
            assert b in road.successors[a]


def test_nearest_lane_gives_signed_lateral_offset() -> None:
    road = load_sumo_net(get_scenario("paper").net_file)
    lane = next(ln for ln in road.lanes.values() if ln.kind == "ring")
    p0, p1 = lane.shape[0], lane.shape[1]
    mid = (p0 + p1) / 2
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    left = np.array([-d[1], d[0]])
    ids, lat, along = road.nearest_lane(np.array([mid, mid + 0.8 * left, mid - 0.8 * left]))
    assert ids[0] == lane.id
    assert lat == pytest.approx([0.0, 0.8, -0.8], abs=1e-6)
    assert along[0] == pytest.approx(np.linalg.norm(p1 - p0) / 2, abs=1e-6)


def test_fit_circle_recovers_a_known_circle() -> None:
    a = np.linspace(0.3, 2.0, 30)
    pts = np.column_stack([12.0 + 7.0 * np.cos(a), -4.0 + 7.0 * np.sin(a)])
    c, r = fit_circle(pts)
    assert c == pytest.approx([12.0, -4.0]) and r == pytest.approx(7.0)
    with pytest.raises(RoadMapError):
        fit_circle(pts[:2])


def _plain_net(tmp_path: Path) -> Path:
    (tmp_path / "x.nod.xml").write_text(
        '<nodes><node id="c" x="0" y="0" type="priority"/><node id="w" x="-100" y="0"/>'
        '<node id="e" x="100" y="0"/><node id="n" x="0" y="100"/></nodes>'
    )
    (tmp_path / "x.edg.xml").write_text(
        '<edges><edge id="we" from="w" to="c"/><edge id="ce" from="c" to="e"/>'
        '<edge id="nc" from="n" to="c"/></edges>'
    )
    subprocess.run(
        [sumo_binary("netconvert"), "-n", "x.nod.xml", "-e", "x.edg.xml", "-o", "x.net.xml"],
        cwd=tmp_path,
        check=True,
        capture_output=True,
    )
    return tmp_path / "x.net.xml"


def test_a_net_without_roundabout_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(RoadMapError, match="no roundabout"):
        load_sumo_net(_plain_net(tmp_path))


def test_missing_and_garbage_map_files(tmp_path: Path) -> None:
    with pytest.raises(RoadMapError, match="not found"):
        load_map(tmp_path / "nope.net.xml")
    bad = tmp_path / "bad.net.xml"
    bad.write_text("<net><edge")
    with pytest.raises(RoadMapError, match="not a readable SUMO network"):
        load_map(bad)
    other = tmp_path / "map.txt"
    other.write_text("x")
    with pytest.raises(RoadMapError, match="unknown map format"):
        load_map(other)


def _geometry(**over: object) -> dict[str, object]:
    geo: dict[str, object] = {
        "centre": [10.0, -5.0],
        "ring_radius": 22.0,
        "lane_width": 3.5,
        "arm_angles_deg": [10, 100, 200, 290],
    }
    geo.update(over)
    return geo


def test_json_map_synthesises_a_consistent_roundabout(tmp_path: Path) -> None:
    path = tmp_path / "geo.json"
    path.write_text(json.dumps(_geometry(ring_lanes=2, arm_lanes=2)))
    road = load_map(path)
    assert road.centre == pytest.approx([10.0, -5.0])
    assert road.ring_radius == pytest.approx(22.0)
    assert road.ring_lane_radii == pytest.approx((23.75, 20.25))
    assert len(road.arms) == 4
    kinds = {lane.kind for lane in road.lanes.values()}
    assert kinds == {
        "approach",
        "exit",
        "ring",
        "entry_connection",
        "exit_connection",
        "ring_connection",
    }
    # connections are geometrically continuous: each via starts where its from-lane ends
    for conn in road.connections:
        via = road.lane(conn.via[0]).shape
        assert np.linalg.norm(road.lane(conn.from_lane).shape[-1] - via[0]) < 1e-6
        assert np.linalg.norm(via[-1] - road.lane(conn.to_lane).shape[0]) < 1e-6
    assert len(road.od_routes()) == 12


def test_sumo_map_exports_to_json_and_back(tmp_path: Path) -> None:
    road = load_sumo_net(get_scenario("three-arm").net_file)
    save_json_map(road, tmp_path / "g.json")
    again = load_json_map(tmp_path / "g.json")
    assert again.centre == pytest.approx(road.centre)
    assert again.ring_radius == pytest.approx(road.ring_radius)
    assert [a.angle for a in again.arms] == pytest.approx([a.angle for a in road.arms])


@pytest.mark.parametrize(
    ("geo", "message"),
    [
        ({"ring_radius": "big"}, "'ring_radius' has the wrong type"),
        ({"centre": [1.0]}, "'centre' must be"),
        ({"arm_angles_deg": [0]}, "at least two arms"),
        ({"arm_angles_deg": [0, 5, 180]}, "too close"),
        ({"ring_radius": -3.0}, "must be positive"),
        ({"colour": "red"}, "unknown key"),
    ],
)
def test_bad_json_maps_name_the_problem(
    tmp_path: Path, geo: dict[str, object], message: str
) -> None:
    path = tmp_path / "g.json"
    path.write_text(json.dumps(_geometry(**geo)))
    with pytest.raises(RoadMapError, match=message):
        load_json_map(path)


def test_json_map_missing_key_and_bad_json(tmp_path: Path) -> None:
    path = tmp_path / "g.json"
    geo = _geometry()
    del geo["lane_width"]
    path.write_text(json.dumps(geo))
    with pytest.raises(RoadMapError, match="missing key 'lane_width'"):
        load_json_map(path)
    path.write_text("{not json")
    with pytest.raises(RoadMapError, match="not a readable JSON"):
        load_json_map(path)


# ------------------------------------------------- arms from the ring nodes (issue 12)
# Nets built by netconvert into a temporary folder, once per module. For each: the arms
# by number as (angle in degrees, approach edges, exit edges). The builder names arm
# edges a<k> counter-clockwise from 0 degrees; the map numbers arms counter-clockwise
# from west, so the names and the numbers differ.
ArmWant = tuple[float, tuple[str, ...], tuple[str, ...]]
GENERATED: dict[str, tuple[RoundaboutSpec, list[ArmWant]]] = {
    "extra-node": (  # a ring node between the east and north arms, with no arm
        RoundaboutSpec("extra-node", "test", radius=25.0, arm_angles=(0.0, 90.0, 180.0, 270.0),
                       ring_nodes=(45.0,), approach_length=60.0),
        [(-180, ("a2_in",), ("a2_out",)), (-90, ("a3_in",), ("a3_out",)),
         (0, ("a0_in",), ("a0_out",)), (90, ("a1_in",), ("a1_out",))],
    ),
    "small-two-lane": (  # the west arm drawn 0.2 degrees north of west: still arm 0
        RoundaboutSpec("small-two-lane", "test", radius=12.0,
                       arm_angles=(0.0, 90.0, 179.8, 270.0), ring_lanes=2, arm_lanes=2,
                       approach_length=60.0, junction_radius=3.0, ring_speed=6.0),
        [(-180, ("a2_in",), ("a2_out",)), (-90, ("a3_in",), ("a3_out",)),
         (0, ("a0_in",), ("a0_out",)), (90, ("a1_in",), ("a1_out",))],
    ),
    "one-way-arms": (  # north: entry only, south: exit only
        RoundaboutSpec("one-way-arms", "test", radius=25.0, arm_angles=(0.0, 90.0, 180.0, 270.0),
                       arm_kinds=("both", "entry", "both", "exit"), approach_length=60.0),
        [(-180, ("a2_in",), ("a2_out",)), (-90, (), ("a3_out",)),
         (0, ("a0_in",), ("a0_out",)), (90, ("a1_in",), ())],
    ),
    "six-arm": (  # six arms, two of them 25 degrees apart (one arm to a 30-degree window)
        RoundaboutSpec("six-arm", "test", radius=40.0,
                       arm_angles=(0.0, 25.0, 100.0, 180.0, 230.0, 300.0), approach_length=60.0),
        [(-180, ("a3_in",), ("a3_out",)), (-130, ("a4_in",), ("a4_out",)),
         (-60, ("a5_in",), ("a5_out",)), (0, ("a0_in",), ("a0_out",)),
         (25, ("a1_in",), ("a1_out",)), (100, ("a2_in",), ("a2_out",))],
    ),
}  # fmt: skip


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, RoadMap]]:
    """Each generated net's folder (net and routes) and its map."""
    out = {}
    for name, (spec, _) in GENERATED.items():
        folder = tmp_path_factory.mktemp(name)
        build_scenario(spec, folder)
        out[name] = (folder, load_sumo_net(folder / f"{name}.net.xml"))
    return out


@pytest.mark.parametrize("name", list(GENERATED))
def test_arms_are_the_ring_nodes_with_arm_edges_numbered_from_west(
    generated: dict[str, tuple[Path, RoadMap]], name: str
) -> None:
    _, road = generated[name]
    want = GENERATED[name][1]
    assert [a.index for a in road.arms] == list(range(len(want)))
    got = [(a.angle, a.approach_edges, a.exit_edges) for a in road.arms]
    assert [(g[1], g[2]) for g in got] == [(w[1], w[2]) for w in want]
    for (angle, _, _), (deg, _, _) in zip(got, want, strict=True):
        assert angle == pytest.approx(math.radians(deg), abs=math.radians(0.05))
    assert road.arms[0].angle == -math.pi  # west is -pi exactly, never +pi
    assert all(-math.pi <= a.angle < math.pi for a in road.arms)
    # each arm is one ring node; a ring node without arm edges is no arm
    nodes = [a.node for a in road.arms]
    assert len(set(nodes)) == len(nodes) and set(nodes) <= set(road.ring_nodes)
    extra = set(road.ring_nodes) - set(nodes)
    assert extra == ({"x0"} if name == "extra-node" else set())
    for arm in road.arms:
        for e in arm.approach_edges:
            assert road.lanes[f"{e}_0"].node == arm.node and road.lanes[f"{e}_0"].arm == arm.index
        for e in arm.exit_edges:
            assert road.lanes[f"{e}_0"].node == arm.node and road.lanes[f"{e}_0"].arm == arm.index
    # the geometry export lists the same arms, and a JSON map numbers them alike
    assert road.to_json_dict()["arm_angles_deg"] == pytest.approx(
        [math.degrees(a.angle) for a in road.arms]
    )
    again = synthesize_map(road.centre, ring_radius=road.ring_radius, lane_width=3.5,
                           arm_angles=[math.radians(w[0]) for w in want])  # fmt: skip
    assert [a.angle for a in again.arms] == pytest.approx([a.angle for a in road.arms], abs=1e-3)


@pytest.mark.parametrize("name", list(GENERATED))
def test_od_routes_of_generated_nets_join_every_entry_to_every_other_exit(
    generated: dict[str, tuple[Path, RoadMap]], name: str
) -> None:
    _, road = generated[name]
    routes = road.od_routes()
    want = {
        (o.index, d.index)
        for o in road.arms
        for d in road.arms
        if o.index != d.index and o.approach_edges and d.exit_edges
    }
    assert set(routes) == want
    ring = set(road.ring_edges)
    for (o, d), edges in routes.items():
        assert edges[0] in road.arms[o].approach_edges
        assert edges[-1] in road.arms[d].exit_edges
        assert set(edges[1:-1]) <= ring
        for a, b in itertools.pairwise(edges):
            assert b in road.successors[a]
        # counter-clockwise: as many ring edges as ring nodes passed from o's node to d's
        nodes = road.ring_nodes
        steps = (nodes.index(road.arms[d].node) - nodes.index(road.arms[o].node)) % len(nodes)
        assert len(edges) - 2 == steps


@pytest.mark.parametrize("name", list(GENERATED))
def test_recordings_on_generated_nets_are_labelled_from_their_topology(
    generated: dict[str, tuple[Path, RoadMap]], name: str
) -> None:
    """Every complete passage reads lane_keep, merge, lane_keep, merge, lane_keep."""
    from roundabout_env.recorder import (
        PASSAGE_SEQUENCE,
        complete_passages,
        policy_sequence,
        record,
    )
    from roundabout_env.scenarios import Scenario

    folder, road = generated[name]
    sc = Scenario.from_net(folder / f"{name}.net.xml", folder / f"{name}.dense.rou.xml")
    tracks = record(sc, 60, seed=3, road=road)
    passages = complete_passages(tracks, road, end_time=60)
    assert len(passages) >= 8
    groups = dict(tracks.groups())
    for tid in passages:
        assert policy_sequence(tracks.policy[groups[tid]]) == PASSAGE_SEQUENCE, tid
    # the ring node of no arm is driven through on the ring, keeping the lane
    assert tracks.lane_id is not None
    for lid in set(tracks.lane_id.tolist()):
        lane = road.lane(str(lid))
        if lane.node is not None and road.arm_of_node(lane.node) is None:
            assert lane.kind == "ring_connection" and lane.policy == "lane_keep"


def test_one_direction_is_one_arm_number_on_paper_and_two_lane() -> None:
    """West 0, south 1, east 2, north 3 on both (west reads -pi on one net, +pi on the other)."""
    for name in ("paper", "two-lane"):
        road = load_sumo_net(get_scenario(name).net_file)
        got = [round(math.degrees(a.angle)) for a in road.arms]
        assert got == [-180, -90, 0, 90], name
        assert road.arms[0].angle == -math.pi
    # and a JSON map of the same directions, written either way round
    for west in (180, -180):
        geo = synthesize_map(np.zeros(2), ring_radius=25.0, lane_width=3.5,
                             arm_angles=[math.radians(a) for a in (0, 90, west, 270)])  # fmt: skip
        assert [round(math.degrees(a.angle)) for a in geo.arms] == [-180, -90, 0, 90]


def test_three_arm_numbering_is_kept() -> None:
    road = load_sumo_net(get_scenario("three-arm").net_file)
    got = [(round(math.degrees(a.angle)), a.approach_edges) for a in road.arms]
    assert got == [(-105, ("a2_in",)), (15, ("a0_in",)), (140, ("a1_in",))]


def test_wrap_arm_angle_reads_near_west_as_minus_pi() -> None:
    tol = ARM_ANGLE_TOLERANCE
    assert tol == pytest.approx(math.radians(0.5))
    for near_west in (math.pi, -math.pi, math.pi - 0.9 * tol, -math.pi + 0.9 * tol, 3 * math.pi):
        assert wrap_arm_angle(near_west) == -math.pi
    assert wrap_arm_angle(math.pi - 2 * tol) == pytest.approx(math.pi - 2 * tol)
    assert wrap_arm_angle(-math.pi + 2 * tol) == pytest.approx(-math.pi + 2 * tol)
    assert wrap_arm_angle(2 * math.pi + 0.3) == pytest.approx(0.3)
