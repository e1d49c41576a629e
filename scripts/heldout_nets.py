"""Two more user-style roundabouts, held out: written by a separate session, never tuned on.

Usage: ``python scripts/heldout_nets.py OUTDIR`` (e.g. ``/tmp/heldout-nets``). Like
``scripts/external_nets.py`` it stands for a user's own nets: plain SUMO XML (nodes +
edges) written here with the standard library only and built with the ``netconvert`` of
the eclipse-sumo wheel. It was written by a session that had not seen the project's
generator, after the scripted agent's last change, and the agent was not changed after
the evaluation on these nets.

h4: 4 arms at 10/100/200/290 deg, R=30 m, 2 ring lanes, two-lane approaches on arms
    10 and 200, approaches 180 m, explicit <roundabout> element.
h3: 3 arms at 45/170/290 deg, R=22 m, 1 ring lane, the 170-deg approach is two edges in
    series (intermediate node 90 m out), approaches 180 m, --roundabouts.guess.
Right-hand traffic: the ring runs counter-clockwise (increasing angle).
Standard library only.
"""

import math
import os
import subprocess
import sys

from roundabout_env.sumo_home import sumo_binary

HERE = sys.argv[1] if len(sys.argv) > 1 else "heldout-nets"
NETCONVERT = sumo_binary("netconvert")


def pol(r, deg, cx=0.0, cy=0.0):
    a = math.radians(deg)
    return cx + r * math.cos(a), cy + r * math.sin(a)


def arc(r, a0, a1, step=6.0):
    """Shape points on the circle from angle a0 to a1 (ccw), endpoints included."""
    if a1 <= a0:
        a1 += 360.0
    n = max(2, math.ceil((a1 - a0) / step))
    pts = [pol(r, a0 + (a1 - a0) * k / n) for k in range(n + 1)]
    return " ".join(f"{x:.2f},{y:.2f}" for x, y in pts)


def write_net(
    name,
    angles,
    radius,
    ring_lanes,
    approach_lanes,
    approach_len,
    split=None,
    explicit_roundabout=True,
    ring_speed=8.33,
    arm_speed=13.89,
):
    """approach_lanes: {arm index: lanes}; split: {arm index: distance of the middle node}."""
    split = split or {}
    nodes = ["<nodes>"]
    edges = ["<edges>"]
    ring_nodes = []
    for i, ang in enumerate(angles):
        x, y = pol(radius, ang)
        nodes.append(f'  <node id="r{i}" x="{x:.2f}" y="{y:.2f}" type="priority"/>')
        ring_nodes.append(f"r{i}")
        ox, oy = pol(radius + approach_len, ang)
        nodes.append(f'  <node id="o{i}" x="{ox:.2f}" y="{oy:.2f}" type="priority"/>')
        lanes = approach_lanes.get(i, 1)
        if i in split:
            mx, my = pol(radius + split[i], ang)
            nodes.append(f'  <node id="m{i}" x="{mx:.2f}" y="{my:.2f}" type="priority"/>')
            chain_in = [(f"in{i}a", f"o{i}", f"m{i}"), (f"in{i}b", f"m{i}", f"r{i}")]
            chain_out = [(f"out{i}a", f"r{i}", f"m{i}"), (f"out{i}b", f"m{i}", f"o{i}")]
        else:
            chain_in = [(f"in{i}", f"o{i}", f"r{i}")]
            chain_out = [(f"out{i}", f"r{i}", f"o{i}")]
        for eid, fr, to in chain_in + chain_out:
            edges.append(
                f'  <edge id="{eid}" from="{fr}" to="{to}" numLanes="{lanes}" '
                f'speed="{arm_speed}" priority="2"/>'
            )
    ring_edges = []
    n = len(angles)
    for i in range(n):
        j = (i + 1) % n
        eid = f"ring{i}{j}"
        ring_edges.append(eid)
        edges.append(
            f'  <edge id="{eid}" from="r{i}" to="r{j}" numLanes="{ring_lanes}" '
            f'speed="{ring_speed}" priority="3" '
            f'shape="{arc(radius, angles[i], angles[j])}"/>'
        )
    if explicit_roundabout:
        edges.append(
            f'  <roundabout nodes="{" ".join(ring_nodes)}" edges="{" ".join(ring_edges)}"/>'
        )
    nodes.append("</nodes>")
    edges.append("</edges>")
    nod = os.path.join(HERE, f"{name}.nod.xml")
    edg = os.path.join(HERE, f"{name}.edg.xml")
    with open(nod, "w") as f:
        f.write("\n".join(nodes) + "\n")
    with open(edg, "w") as f:
        f.write("\n".join(edges) + "\n")
    cmd = [
        NETCONVERT,
        "--node-files",
        nod,
        "--edge-files",
        edg,
        "--no-turnarounds",
        "true",
        "--output-file",
        os.path.join(HERE, f"{name}.net.xml"),
    ]
    if not explicit_roundabout:
        cmd += ["--roundabouts.guess", "true"]
    print(" ".join(cmd))
    subprocess.run(cmd, check=True, capture_output=True)


def write_h4_routes(n_arms=4, per_arm=300.0):
    lines = [
        "<routes>",
        '  <vType id="car" vClass="passenger" length="4.6" minGap="2.5" accel="2.6" '
        'decel="4.5" sigma="0.5" maxSpeed="16.7" speedFactor="normc(1,0.1,0.2,2)"/>',
        '  <vType id="van" vClass="delivery" length="6.5" minGap="2.5" accel="2.0" '
        'decel="4.0" sigma="0.5" maxSpeed="15.3" speedFactor="normc(1,0.1,0.2,2)"/>',
        '  <vType id="truck" vClass="truck" length="12.0" minGap="3.0" accel="1.2" '
        'decel="3.5" sigma="0.5" maxSpeed="13.9" width="2.5"/>',
        '  <vTypeDistribution id="mix" vTypes="car van truck" probabilities="0.85 0.08 0.07"/>',
    ]
    for i in range(n_arms):
        for j in range(n_arms):
            if i == j:
                continue
            lines.append(
                f'  <flow id="f{i}{j}" type="mix" begin="0" end="36000" '
                f'from="in{i}" to="out{j}" vehsPerHour="{per_arm / (n_arms - 1):.1f}" '
                f'departLane="best" departSpeed="max"/>'
            )
    lines.append("</routes>")
    with open(os.path.join(HERE, "h4.rou.xml"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    os.makedirs(HERE, exist_ok=True)
    write_net(
        "h4",
        [10, 100, 200, 290],
        30.0,
        ring_lanes=2,
        approach_lanes={0: 2, 2: 2},
        approach_len=180.0,
        explicit_roundabout=True,
    )
    write_net(
        "h3",
        [45, 170, 290],
        22.0,
        ring_lanes=1,
        approach_lanes={},
        approach_len=180.0,
        split={1: 90.0},
        explicit_roundabout=False,
    )
    write_h4_routes()
