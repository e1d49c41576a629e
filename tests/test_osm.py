"""``net_from_osm`` and ``roundabout net from-osm`` on OpenStreetMap extracts drawn here.

Each test draws its own small OSM XML file: nodes in latitude and longitude near 48 N,
11 E, placed from metres east and north of that point, a ring of one-way ways tagged
``junction=roundabout`` (counter-clockwise, right-hand traffic) and two-way arms.
netconvert projects it to UTM (zone 32), whose grid is turned about 1.5 degrees from
true north there, so the arms' angles come out that much more than drawn.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from predictor.roadmap import load_map, load_sumo_net
from roundabout_env.scenarios.osm import OsmImportError, net_from_osm, net_roundabouts

LAT0, LON0 = 48.0, 11.0
#: Metres per degree of latitude and of longitude at LAT0 (WGS84).
M_LAT = 111132.954 - 559.822 * math.cos(2 * math.radians(LAT0))
M_LON = 111412.84 * math.cos(math.radians(LAT0)) - 93.5 * math.cos(3 * math.radians(LAT0))
#: UTM zone 32's grid convergence at LAT0, LON0 (2 degrees east of its meridian), deg.
CONVERGENCE = math.degrees(
    math.atan(math.tan(math.radians(LON0 - 9.0)) * math.sin(math.radians(LAT0)))
)


class Osm:
    """An OSM XML file being drawn, in metres east (x) and north (y) of LAT0, LON0."""

    def __init__(self) -> None:
        self.nodes: list[str] = []
        self.ways: list[str] = []
        self._ids = 0

    def node(self, x: float, y: float, **tags: str) -> int:
        self._ids += 1
        lat, lon = LAT0 + y / M_LAT, LON0 + x / M_LON
        tgs = "".join(f'<tag k="{k}" v="{v}"/>' for k, v in tags.items())
        self.nodes.append(f'  <node id="{self._ids}" lat="{lat:.8f}" lon="{lon:.8f}">{tgs}</node>')
        return self._ids

    def way(self, refs: list[int], **tags: str) -> int:
        self._ids += 1
        nds = "".join(f'<nd ref="{r}"/>' for r in refs)
        tgs = "".join(f'<tag k="{k}" v="{v}"/>' for k, v in tags.items())
        self.ways.append(f'  <way id="{self._ids}">{nds}{tgs}</way>')
        return self._ids

    def roundabout(
        self,
        centre: tuple[float, float] = (0.0, 0.0),
        radius: float = 25.0,
        arms: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0),
        length: float = 170.0,
        split: tuple[float, ...] = (),
        speed_change: tuple[float, ...] = (),
        entry_only: tuple[float, ...] = (),
        tagged: bool = True,
        points: int = 16,
        clockwise: bool = False,
        maxspeed: tuple[str, str] | None = None,
    ) -> tuple[int, list[int]]:
        """A ring of ``points`` nodes, one closed way; an arm at each angle of ``arms`` (deg).

        The ring's nodes are at multiples of 360 / ``points`` degrees, so arm angles must
        be too. An arm whose angle is in ``split`` is drawn as two ways with the same tags,
        one in ``speed_change`` as two ways of different speed limits, one in
        ``entry_only`` as a one-way road into the ring. The ring's way runs
        counter-clockwise (right-hand traffic) unless ``clockwise``. ``maxspeed``: the
        (ring, arms) ``maxspeed`` tags in km/h, else none (netconvert's type defaults).
        Returns the ring's way id and its nodes.
        """
        cx, cy = centre
        step = 360.0 / points
        ring = [
            self.node(cx + radius * math.cos(math.radians(k * step)),
                      cy + radius * math.sin(math.radians(k * step)))
            for k in range(points)
        ]  # fmt: skip
        tags = {"highway": "tertiary", "oneway": "yes", "name": "Test Circle"}
        if tagged:
            tags["junction"] = "roundabout"
        arm_tags = {"highway": "secondary"}
        if maxspeed is not None:
            tags["maxspeed"], arm_tags["maxspeed"] = maxspeed
        refs = [*ring, ring[0]]
        way = self.way(refs[::-1] if clockwise else refs, **tags)
        for angle in arms:
            a = math.radians(angle)
            out = [self.node(cx + (radius + d) * math.cos(a), cy + (radius + d) * math.sin(a))
                   for d in (length / 2, length)]  # fmt: skip
            refs = [ring[round(angle / step) % points], *out]
            if angle in split or angle in speed_change:
                far = {"maxspeed": "70"} if angle in speed_change else {}
                self.way(refs[:2], highway="secondary", maxspeed="50")
                self.way(refs[1:], **{"highway": "secondary", "maxspeed": "50", **far})
            elif angle in entry_only:
                self.way(refs[::-1], **arm_tags, oneway="yes")
            else:
                self.way(refs, **arm_tags)
        return way, ring

    def write(self, path: Path) -> Path:
        body = "\n".join(self.nodes + self.ways)
        path.write_text(
            f'<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6">\n{body}\n</osm>\n'
        )
        return path


def drawn(tmp_path: Path, name: str = "area.osm", **ring: object) -> Path:
    osm = Osm()
    osm.roundabout(**ring)  # type: ignore[arg-type]
    return osm.write(tmp_path / name)


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "agents.cli", *args], capture_output=True, text=True, check=False
    )


# ------------------------------------------------------------------------------ library
def test_the_drawn_roundabout_is_the_net_s_with_a_route_for_every_arm_pair(tmp_path: Path) -> None:
    area = drawn(tmp_path, arms=(0.0, 90.0, 180.0, 270.0), split=(90.0,), speed_change=(180.0,))
    road = load_sumo_net(net_from_osm(area, tmp_path / "area.net.xml"))
    assert abs(road.ring_radius - 25.0) < 2.0
    assert len(road.ring_lane_radii) == 1
    want = [-180.0, -90.0, 0.0, 90.0]  # numbered from west: west, south, east, north
    got = [math.degrees(arm.angle) for arm in road.arms]
    assert got == pytest.approx([w + CONVERGENCE for w in want], abs=0.5), got
    assert all(arm.approach_edges and arm.exit_edges for arm in road.arms)
    # the north arm, two ways of the same tags, is one approach edge of its whole length
    north = road.arms[3]
    assert len(north.approach_edges) == 1
    assert road.lanes[f"{north.approach_edges[0]}_0"].length > 150.0
    routes = road.od_routes()
    assert set(routes) == {(o, d) for o in range(4) for d in range(4) if o != d}
    for (o, d), edges in routes.items():
        kinds = [road.lanes[f"{e}_0"].kind for e in edges]
        into, out = kinds.index("ring"), len(kinds) - kinds[::-1].index("ring")
        assert edges[into - 1] in road.arms[o].approach_edges, (o, d, edges)
        assert edges[out] in road.arms[d].exit_edges, (o, d, edges)
        # a route starts at its arm's far end (the west arm's two edges of different
        # speeds included), not on the exit with a U-turn at the dead end
        assert "exit" not in kinds[:into] and "approach" not in kinds[out:], (o, d, edges)
        assert sum(road.lanes[f"{e}_0"].length for e in edges[:into]) > 140.0, (o, d, edges)


def test_a_one_way_ring_without_the_roundabout_tag_is_guessed(tmp_path: Path) -> None:
    out = net_from_osm(drawn(tmp_path, tagged=False, arms=(0.0, 120.0, 240.0), points=12),
                       tmp_path / "guessed.net.xml")  # fmt: skip
    road = load_sumo_net(out)
    assert len(road.arms) == 3 and len(road.od_routes()) == 6
    assert "(guessed)" in net_roundabouts(out)[0].describe()


def test_a_roundabout_of_two_arms_with_dead_ends_is_kept(tmp_path: Path) -> None:
    road = load_sumo_net(net_from_osm(drawn(tmp_path, arms=(0.0, 90.0)), tmp_path / "two.net.xml"))
    assert len(road.arms) == 2 and set(road.od_routes()) == {(0, 1), (1, 0)}


def test_footways_cycleways_and_a_crossing_s_traffic_light_leave_the_arms_whole(
    tmp_path: Path,
) -> None:
    osm = Osm()
    _, ring = osm.roundabout(arms=(0.0, 90.0, 180.0))
    # the south arm crosses a footway and a cycleway at nodes, one with a traffic light
    crossings = [osm.node(0.0, -60.0), osm.node(0.0, -100.0, highway="traffic_signals")]
    osm.way([ring[12], *crossings, osm.node(0.0, -195.0)], highway="secondary")
    for node, path in zip(crossings, ("footway", "cycleway"), strict=True):
        y = -60.0 if path == "footway" else -100.0
        osm.way([osm.node(-30.0, y), node, osm.node(30.0, y)], highway=path)
    out = net_from_osm(osm.write(tmp_path / "paths.osm"), tmp_path / "paths.net.xml")
    text = out.read_text()
    assert "highway.footway" not in text and "highway.cycleway" not in text
    road = load_sumo_net(out)
    south = road.arms[1]
    assert len(south.approach_edges) == 1 and len(south.exit_edges) == 1
    assert road.lanes[f"{south.approach_edges[0]}_0"].length > 150.0


def test_of_two_roundabouts_the_tagged_one_or_the_one_of_the_given_way(tmp_path: Path) -> None:
    osm = Osm()
    # an untagged ring (guessed) west, a tagged one 400 m east, joined by a road
    west_way, west_ring = osm.roundabout(tagged=False, arms=(90.0, 180.0, 270.0))
    east_way, east_ring = osm.roundabout(centre=(400.0, 0.0), arms=(0.0, 90.0, 270.0))
    osm.way([west_ring[0], osm.node(200.0, 0.0), east_ring[8]], highway="secondary")
    area = osm.write(tmp_path / "two.osm")
    out = tmp_path / "two.net.xml.gz"  # compressed, read and rewritten through gzip
    net_from_osm(area, out)
    found = net_roundabouts(out)
    assert len(found) == 2 and str(east_way) in found[0].ways and found[0].tagged
    assert load_map(out).centre[0] > load_map(out).ring_radius + 300.0  # the east one
    assert sorted(w for rb in found for w in rb.ways) == sorted([str(west_way), str(east_way)])
    net_from_osm(area, out, roundabout=west_way)
    assert str(west_way) in net_roundabouts(out)[0].ways
    road = load_map(out)
    assert road.centre[0] < 250.0 and len(road.arms) == 4
    with pytest.raises(OsmImportError, match=rf"{area}: no roundabout of OSM way 999.*{west_way}"):
        net_from_osm(area, out, roundabout=999)


@pytest.mark.parametrize(
    ("case", "words"),
    [
        ("one arm", "fewer than two arms"),
        ("entries only", "has no route from an entry to another arm's exit"),
        ("clockwise", "circulates clockwise"),
        ("a net file", "not an OSM XML file (its root element is <net>)"),
    ],
)
def test_an_unusable_roundabout_or_file_is_an_error_naming_the_file(
    tmp_path: Path, case: str, words: str
) -> None:
    if case == "one arm":
        area = drawn(tmp_path, arms=(0.0,))
    elif case == "entries only":
        area = drawn(tmp_path, arms=(0.0, 120.0, 240.0), entry_only=(0.0, 120.0, 240.0), points=12)
    elif case == "clockwise":
        area = drawn(tmp_path, clockwise=True)
    else:
        area = net_from_osm(drawn(tmp_path), tmp_path / "a.net.xml")
    with pytest.raises(OsmImportError, match=rf"^{re.escape(str(area))}: .*{re.escape(words)}"):
        net_from_osm(area, tmp_path / "out.net.xml")
    assert not (tmp_path / "out.net.xml").exists()


# ---------------------------------------------------------------------------- command
def test_net_from_osm_command_prints_the_summary(tmp_path: Path) -> None:
    area = drawn(tmp_path, arms=(0.0, 90.0, 180.0))
    out = tmp_path / "my.net.xml"
    res = run("net", "from-osm", str(area), "--out", str(out))
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    assert len(lines) == 1, res.stdout
    assert lines[0].startswith(f"{area} -> {out}: roundabout of OSM way ")
    arms = "3 arms at -178.5, 1.5, 91.5 deg"  # drawn at 180, 0 and 90 degrees
    for words in ("'Test Circle'", "ring radius 24.", "1 ring lane(s)", arms, "6 routes"):
        assert words in lines[0], lines[0]
    assert len(load_map(out).od_routes()) == 6


def test_net_from_osm_command_names_the_other_roundabouts_and_takes_one(tmp_path: Path) -> None:
    osm = Osm()
    east_way, east_ring = osm.roundabout(centre=(400.0, 0.0), arms=(0.0, 90.0, 270.0))
    west_way, west_ring = osm.roundabout(tagged=False, arms=(90.0, 180.0, 270.0))
    osm.way([west_ring[0], osm.node(200.0, 0.0), east_ring[8]], highway="secondary")
    area, out = osm.write(tmp_path / "two.osm"), tmp_path / "two.net.xml"
    res = run("net", "from-osm", str(area), "--out", str(out), "--roundabout", str(west_way))
    assert res.returncode == 0, res.stderr
    assert (
        f"roundabout of OSM way {west_way} 'Test Circle' (guessed), 1 of 2 (the others: OSM "
        f"way {east_way} 'Test Circle'; --roundabout WAY picks one): ring radius 24."
    ) in res.stdout, res.stdout
    assert load_map(out).centre[0] < 250.0


@pytest.mark.parametrize("case", ["missing", "no roundabout", "garbage"])
def test_net_from_osm_command_errors_are_one_line_and_keep_an_existing_out(
    tmp_path: Path, case: str
) -> None:
    area = tmp_path / "area.osm"
    if case == "no roundabout":  # a crossroads
        osm = Osm()
        centre = osm.node(0.0, 0.0)
        for x, y in ((150.0, 0.0), (0.0, 150.0), (-150.0, 0.0), (0.0, -150.0)):
            osm.way([centre, osm.node(x, y)], highway="secondary")
        osm.write(area)
        want = "the net has no roundabout"
    elif case == "garbage":
        area.write_text('<osm version="0.6"><node id="1" lat="48.0" lon=11.0/></osm>\n')
        want = "netconvert could not convert it: Error: "
    else:
        want = "OSM file not found"
    fresh, old = tmp_path / "fresh.net.xml", tmp_path / "old.net.xml"
    old.write_text("an old net\n")
    for out in (fresh, old):
        res = run("net", "from-osm", str(area), "--out", str(out))
        assert res.returncode == 2, res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
        assert lines[0].startswith(f"roundabout net from-osm: error: {area}: "), lines[0]
        assert want in lines[0], lines[0]
    assert not fresh.exists()
    assert old.read_text() == "an old net\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["old.net.xml", *(["area.osm"] if case != "missing" else [])]
    )  # nothing half-written, no temporary folder left


@pytest.mark.parametrize("obs_mode", ["truth", "measured", "predicted"])
def test_an_osm_net_runs_episodes_in_every_mode_and_passes_the_checkers(
    tmp_path: Path, obs_mode: str
) -> None:
    import gymnasium as gym

    import roundabout_env  # noqa: F401  (registers the ids)
    from agents.scripted import AGENTS
    from tests.checks import assert_checkers_pass

    osm = drawn(tmp_path, arms=(0.0, 90.0, 202.5, 270.0), maxspeed=("30", "50"), length=260.0)
    net = net_from_osm(osm, tmp_path / "area.net.xml")
    env = gym.make("Roundabout-v0", net_file=str(net), obs_mode=obs_mode, warmup=30.0)
    try:
        assert_checkers_pass(env)
        agent = AGENTS["scripted-predictive"].for_env(env)
        routes = set()
        for seed in range(2):
            obs, info = env.reset(seed=seed)
            agent.reset()
            for _ in range(120):
                obs, _, term, trunc, info = env.step(agent.act(obs, info))
                assert env.observation_space.contains(obs)
                if term or trunc:
                    break
            assert term or trunc
            if obs_mode == "predicted":  # the agent's own mode: it gets through
                assert info["is_success"], (seed, info["route"], info["time"])
            routes.add(info["route"])
        assert routes <= set(env.unwrapped._routes) and len(env.unwrapped.road.arms) == 4
    finally:
        env.close()


def test_roundabout_guessing_is_asked_for_not_left_to_netconverts_default(tmp_path: Path) -> None:
    """netconvert writes the options it was given into the net's header; guessing is one."""
    import xml.etree.ElementTree as ET

    out = net_from_osm(drawn(tmp_path, tagged=False, arms=(0.0, 120.0, 240.0), points=12),
                       tmp_path / "guessed.net.xml")  # fmt: skip
    text = out.read_text()
    end = "</netconvertConfiguration>"
    header = text[text.index("<netconvertConfiguration") : text.index(end) + len(end)]
    given = {el.tag: el.get("value") for el in ET.fromstring(header).iter()}
    assert given.get("roundabouts.guess") == "true"
