"""The environment on the user's own SUMO net, with and without a route file.

The nets here are written by the tests as a user would write them (plain XML in their own
naming, netconvert guessing the roundabout), not with the project's scenario builder, and
the expected values come from the net files through sumolib, not from the env's map.
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import roundabout_env  # noqa: F401  (registers the ids)
from agents.cli import main
from roundabout_env.config import ConfigError
from roundabout_env.sumo_home import sumo_binary
from tests.checks import assert_checkers_pass

MODES = ("truth", "measured", "predicted")


def write_net(
    folder: Path,
    name: str = "mine",
    radius: float = 22.0,
    arms: dict[str, tuple[float, list[float]]] | None = None,
    roundabout: bool = True,
    turnarounds: bool = False,
) -> Path:
    """A roundabout of arc-shaped ring edges between arm nodes; netconvert guesses the ring.

    ``arms``: name -> (angle in degrees, lengths of the approach's edges from the ring
    outward); each arm is a two-way road of those edges. ``roundabout=False`` gives the
    same roads meeting at one plain junction instead (no ring). ``turnarounds``: leave
    netconvert's U-turns at the dead ends in (its default), as a user might.
    """
    arms = arms or {
        "north": (80.0, [200.0]),
        "west": (170.0, [80.0, 120.0]),  # split 80 m out by a junction
        "south": (260.0, [180.0]),
        "east": (355.0, [160.0]),
    }
    nodes, edges = ["<nodes>"], ["<edges>"]
    ring = []
    for arm, (deg, lengths) in sorted(arms.items(), key=lambda kv: kv[1][0]):
        c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
        base = radius if roundabout else 0.0
        at = f"ring_{arm}" if roundabout else "centre"
        if roundabout:
            nodes.append(f'<node id="{at}" x="{base * c:.2f}" y="{base * s:.2f}" type="priority"/>')
            ring.append(at)
        prev, dist = at, base
        for k, length in enumerate(lengths):
            dist += length
            node = f"{arm}_{k}"
            kind = "dead_end" if k == len(lengths) - 1 else "priority"
            nodes.append(f'<node id="{node}" x="{dist * c:.2f}" y="{dist * s:.2f}" type="{kind}"/>')
            edges.append(
                f'<edge id="{arm}_in_{k}" from="{node}" to="{prev}" numLanes="1" speed="13.9"/>'
            )
            edges.append(
                f'<edge id="{arm}_out_{k}" from="{prev}" to="{node}" numLanes="1" speed="13.9"/>'
            )
            prev = node
    if roundabout:  # counter-clockwise arcs, drawn with a point every 5 degrees
        angles = sorted(deg for deg, _ in arms.values())
        for i, (a, b) in enumerate(zip(ring, ring[1:] + ring[:1], strict=True)):
            a0, a1 = angles[i], angles[(i + 1) % len(angles)] + (360.0 if i == len(ring) - 1 else 0)
            pts = [a0 + (a1 - a0) * j / 24 for j in range(25)]
            shape = " ".join(
                f"{radius * math.cos(math.radians(p)):.2f},{radius * math.sin(math.radians(p)):.2f}"
                for p in pts
            )
            edges.append(f'<edge id="circ_{a}" from="{a}" to="{b}" numLanes="1" speed="8.3" '
                         f'priority="3" shape="{shape}"/>')  # fmt: skip
    else:
        nodes.append('<node id="centre" x="0" y="0" type="priority"/>')
    nodes.append("</nodes>")
    edges.append("</edges>")
    (folder / f"{name}.nod.xml").write_text("\n".join(nodes))
    (folder / f"{name}.edg.xml").write_text("\n".join(edges))
    net = folder / f"{name}.net.xml"
    subprocess.run(
        [sumo_binary("netconvert"), "-n", f"{name}.nod.xml", "-e", f"{name}.edg.xml",
         "-o", net.name, "--roundabouts.guess", "true",
         "--no-turnarounds", "false" if turnarounds else "true"],
        cwd=folder, check=True, capture_output=True,
    )  # fmt: skip
    return net


@pytest.fixture(scope="module")
def user_net(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_net(tmp_path_factory.mktemp("net"))


def test_the_ego_drives_the_users_net_from_its_arms(user_net: Path) -> None:
    import sumolib

    net = sumolib.net.readNet(str(user_net), withInternal=True)
    env = gym.make("Roundabout-v0", net_file=str(user_net), ego_route=None, warmup=30.0)
    try:
        road = env.unwrapped.road
        # four arms numbered CCW from west by angle in [-180, 180): 260 deg (-100) is
        # arm 0, then 355 (-5), 80 and 170
        assert len(road.arms) == 4
        assert [round(math.degrees(a.angle)) % 360 for a in road.arms] == [260, 355, 80, 170]
        # netconvert puts a lane right of the drawn edge line: outward on a CCW ring,
        # by half SUMO's default lane width of 3.2 m
        assert road.ring_radius == pytest.approx(22.0 + 1.6, abs=0.2)
        assert sorted(env.unwrapped._routes) == [
            (o, d) for o in range(4) for d in range(4) if o != d
        ]
        seen = set()
        for seed in range(4):
            obs, info = env.reset(seed=seed)
            assert env.observation_space.contains(obs)
            seen.add(info["route"])
        assert len(seen) > 1  # routes are drawn over the net's arms
        assert env.unwrapped.scenario.name == "mine"
    finally:
        env.close()
    # the ego starts ego_start (100 m) before the yield line, also on the west arm,
    # whose approach is two edges: 20 m + the junction on the outer edge of 120 m
    env = gym.make("Roundabout-v0", net_file=str(user_net), ego_route=(3, 1), warmup=10.0)
    try:
        _, info = env.reset(seed=0)
        states = env.unwrapped._states
        e = states.index("ego")
        outer, inner = net.getEdge("west_in_1"), net.getEdge("west_in_0")
        junction = sum(
            net.getLane(c.getViaLaneID()).getLength()
            for c in outer.getLanes()[0].getOutgoing()
            if c.getToLane().getEdge() is inner and c.getViaLaneID()
        )
        expected = outer.getLength() - (100.0 - inner.getLength() - junction)
        assert states.lane[e] == "west_in_1_0"
        assert states.lane_position[e] == pytest.approx(expected, abs=1.0)
        features = obs_features(env, info)
        assert features["to_ring"] == pytest.approx(100.0, abs=1.0)
        for _ in range(200):
            _, _, term, trunc, info = env.step(3)  # full throttle: it gets to the ring
            if term or trunc:
                break
        assert info["collision"] or info["is_success"] or trunc
    finally:
        env.close()
    # 50 m before the ring is on the inner edge of 80 m, 30 m along it
    env = gym.make("Roundabout-v0", net_file=str(user_net), ego_route=(3, 1), ego_start=50.0)
    try:
        _, info = env.reset(seed=0)
        states = env.unwrapped._states
        e = states.index("ego")
        assert states.lane[e] == "west_in_0_0"
        assert states.lane_position[e] == pytest.approx(inner.getLength() - 50.0, abs=1.0)
        assert obs_features(env, info)["to_ring"] == pytest.approx(50.0, abs=1.0)
    finally:
        env.close()


def obs_features(env: gym.Env, info: dict) -> dict[str, float]:
    """The ego's distance to the ring from the info's ego state."""
    ego = info["ego"]
    return {"to_ring": ego.ring_position - ego.route_position}


def test_a_route_file_gives_the_traffic(user_net: Path, tmp_path: Path) -> None:
    routes = tmp_path / "mine.rou.xml"
    routes.write_text(
        """<routes>
    <vType id="lorry" vClass="truck" length="12" maxSpeed="20" accel="1" decel="3"/>
    <route id="ns" edges="north_in_0 circ_ring_north circ_ring_west south_out_0"/>
    <flow id="lorries" type="lorry" route="ns" begin="0" end="3600" period="6"/>
</routes>
"""
    )
    env = gym.make("Roundabout-v0", net_file=str(user_net), route_file=str(routes), warmup=40.0)
    try:
        env.reset(seed=0)
        sim, states = env.unwrapped._sim, env.unwrapped._states
        others = [v for v in states.ids if v != "ego"]
        assert others and {sim.vehicle_type(v) for v in others} == {"lorry"}
        assert set(states.length[[states.index(v) for v in others]]) == {12.0}
    finally:
        env.close()


def test_a_route_the_net_cannot_drive_is_named(
    user_net: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from roundabout_env.sumo_adapter import SumoStartError

    routes = tmp_path / "bad.rou.xml"
    routes.write_text(
        '<routes><route id="r" edges="north_in_0 south_out_0"/>'
        '<flow id="f" route="r" begin="0" end="100" period="5"/></routes>'
    )
    env = gym.make("Roundabout-v0", net_file=str(user_net), route_file=str(routes))
    try:
        with pytest.raises(SumoStartError, match=r"bad\.rou\.xml.*north_in_0"):
            env.reset(seed=0)
    finally:
        env.close()

    # in training the reset fails in the env's own process: one line, not the pipe's traceback
    out = tmp_path / "run"
    rc = main(["train", "--obs-mode", "truth", "--timesteps", "256", "--n-envs", "1",
               "--eval-every", "0", "--checkpoint-every", "0", "--no-progress",
               "--env-option", f"net_file={user_net}", "--env-option", f"route_file={routes}",
               "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "a training environment's process stopped (EOFError)" in err, err
    assert "Traceback" not in err and (out / "config.json").is_file()
    assert "DAgger labels" not in err  # there were none: the run had no --imitate


@pytest.mark.parametrize("obs_mode", MODES)
def test_checkers_pass_on_a_user_net(user_net: Path, obs_mode: str) -> None:
    env = gym.make("Roundabout-v0", net_file=str(user_net), obs_mode=obs_mode, warmup=20.0)
    try:
        assert_checkers_pass(env)
        env.reset(seed=1)
        for _ in range(10):
            obs, *_ = env.step(env.action_space.sample())
            assert env.observation_space.contains(obs)
    finally:
        env.close()


def test_bad_nets_and_options_are_named(user_net: Path, tmp_path: Path) -> None:
    cross = write_net(tmp_path, "cross", roundabout=False)
    short = write_net(
        tmp_path, "short",
        arms={"a": (0.0, [150.0]), "b": (120.0, [60.0]), "c": (240.0, [150.0])},
    )  # fmt: skip
    text = tmp_path / "notes.txt"
    text.write_text("not xml <")
    wrong_root = tmp_path / "net-as-routes.xml"
    wrong_root.write_text("<net/>")
    cases = [
        ({"net_file": str(tmp_path / "nope.net.xml")}, "option 'net_file': "),
        ({"net_file": str(cross)}, "no roundabout"),
        ({"net_file": str(user_net), "scenario": "paper"}, "give one of them"),
        ({"route_file": str(wrong_root)}, "'route_file' goes with 'net_file'"),
        ({"net_file": str(user_net), "route_file": str(text)}, "route_file': " + str(text)),
        ({"net_file": str(user_net), "route_file": str(wrong_root)}, "root element is <net>"),
        ({"net_file": str(user_net), "ego_route": (0, 9)}, "is not a route of 'mine'"),
        ({"net_file": str(short)}, "the approach of arm 2 (5"),
        ({"net_file": 7}, "must be a file path"),
        ({"scenario": "mine"}, "or give net_file="),
    ]
    for options, message in cases:
        with pytest.raises(ConfigError, match=None) as err:
            gym.make("Roundabout-v0", **options)
        assert message in str(err.value), (options, str(err.value))
    # the short arm's own remedy works: ego_start at most its approach
    gym.make("Roundabout-v0", net_file=str(short), ego_start=50.0).close()
    with pytest.raises(ConfigError, match="give ego_start=5"):
        gym.make("Roundabout-v0", net_file=short, ego_route=(2, 0))  # a Path is fine too


def test_evaluate_on_a_user_net(user_net: Path, tmp_path: Path) -> None:
    import json

    out = tmp_path / "e.json"
    rc = main(["evaluate", "--agent", "scripted-predictive", "--episodes", "2", "--workers", "1",
               "--env-option", f"net_file={user_net}", "--json", str(out)])  # fmt: skip
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["agents"]["scripted-predictive"]["episodes"] == 2
    assert np.isfinite(doc["agents"]["scripted-predictive"]["success_rate"])


def test_the_ego_s_route_position_stays_on_its_drawn_route(tmp_path: Path) -> None:
    """On a ring of many short straight edges SUMO's lane lengths differ from the drawn ones.

    The ego's route position (its front bumper's arc length) must stay half its length
    ahead of where its centre projects onto the route centreline (measured with the
    scripted agents' own projection); integrating its speed drifted 6 m in a passage.
    """
    import sys

    from agents.scripted import RoutePath

    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, str(root / "scripts" / "external_nets.py"), str(tmp_path)],
                   check=True, capture_output=True)  # fmt: skip
    env = gym.make("Roundabout-v0", net_file=str(tmp_path / "ext6.net.xml"), ego_route=(1, 5))
    try:
        _, info = env.reset(seed=8)
        path = RoutePath(info["ego"].route_xy)
        offsets = []
        for k in range(120):
            _, _, term, trunc, info = env.step(3 if k % 3 else 2)
            ego = info["ego"]
            if term or trunc:
                break
            s, _, _ = path.project(ego.xy[None])
            offsets.append(ego.route_position - float(s[0]))
        assert len(offsets) > 30 and ego.route_position > ego.ring_position + 60.0
        half = 0.5 * float(env.unwrapped._states.length[env.unwrapped._states.index("ego")])
        assert np.allclose(offsets, half, atol=0.3), np.round(offsets, 1)
    finally:
        env.close()


def test_a_net_with_netconverts_u_turns_still_routes_from_approach_to_exit(tmp_path: Path) -> None:
    net = write_net(tmp_path, "uturns", turnarounds=True)
    env = gym.make("Roundabout-v0", net_file=str(net))
    try:
        routes = env.unwrapped._routes
        assert len(routes) == 12
        for edges in routes.values():
            # from the outermost approach edge in to the outermost exit edge out: not out
            # along the origin's exit, round its dead end and back (netconvert's U-turn)
            assert "_in_" in edges[0] and "_out_" in edges[-1], edges
            assert not any("_out_" in e for e in edges[:-2]) and edges[0].endswith(("_0", "_1"))
    finally:
        env.close()


def test_files_that_are_not_what_they_claim_are_named(
    user_net: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import gzip

    write_net(tmp_path, "cross", roundabout=False)
    with pytest.raises(ConfigError, match=r"cross\.nod\.xml: not a SUMO network \(the root"):
        gym.make("Roundabout-v0", net_file=str(tmp_path / "cross.nod.xml"))
    with pytest.raises(ConfigError, match="'random_roundabout' goes with scenario='random'"):
        gym.make("Roundabout-v0", net_file=str(user_net), random_roundabout={"radius": 30})
    packed = tmp_path / "mine.net.xml.gz"
    packed.write_bytes(gzip.compress(user_net.read_bytes()))
    env = gym.make("Roundabout-v0", net_file=str(packed))
    try:
        assert env.unwrapped.scenario.name == "mine" and len(env.unwrapped.road.arms) == 4
    finally:
        env.close()
    rc = main(["record", "--net", str(user_net), "--routes", str(tmp_path / "cross.nod.xml"),
               "--seconds", "5", "--seed", "1", "--out", str(tmp_path / "t.csv")])  # fmt: skip
    assert rc == 2 and not (tmp_path / "t.csv").exists()
    assert "--routes: " in capsys.readouterr().err


def test_passages_through_an_arm_of_two_edges_are_complete(user_net: Path) -> None:
    from roundabout_env.recorder import complete_passages, record
    from roundabout_env.scenarios import Scenario

    scenario = Scenario.from_net(user_net)
    tracks = record(scenario, 240.0, seed=3)
    road = env_road(user_net)
    got = set(complete_passages(tracks, road, end_time=240.0))
    # by the lane names of this net: in by some arm's inner approach edge (<arm>_in_0),
    # out by an exit (<arm>_out_0), off the net before the end, starting and ending off
    # the ring (the ring edges are circ_*, junction lanes start with ':')
    want = set()
    for tid, idx in tracks.groups():
        lanes = [str(v) for v in tracks.lane_id[idx]]
        ins = [i for i, v in enumerate(lanes) if "_in_0_" in v]
        if not ins or tracks.time[idx[-1]] >= 240.0 - 1e-9:
            continue
        if lanes[0].startswith((":", "circ_")) or lanes[-1].startswith((":", "circ_")):
            continue
        if any("_out_0_" in v for v in lanes[ins[0] :]):
            want.add(tid)
    assert got == want
    west = {tid for tid, idx in tracks.groups() if str(tracks.lane_id[idx[0]]) == "west_in_1_0"}
    assert west & got  # passages from the outer edge of the two-edge arm count


def env_road(net: Path):  # type: ignore[no-untyped-def]
    from predictor.roadmap import load_sumo_net

    return load_sumo_net(net)
