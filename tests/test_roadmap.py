import itertools
import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from predictor.roadmap import (
    RoadMapError,
    fit_circle,
    load_json_map,
    load_map,
    load_sumo_net,
    save_json_map,
)
from roundabout_env.scenarios import get_scenario
from roundabout_env.scenarios.build import SPECS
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
