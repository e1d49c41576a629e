"""Build roundabout scenarios from parameters: plain SUMO XML, then ``netconvert``.

A scenario is a ring of ``ring_lanes`` lanes with radius ``radius`` (metres, from the
roundabout centre to the centre of the carriageway), and one two-way arm per entry in
``arm_angles`` (degrees, counter-clockwise from +x, the direction from the centre to the
arm). Traffic drives on the right, so the ring circulates counter-clockwise.

For each scenario this module writes, into ``roundabout_env/scenarios/<name>/``:

- ``<name>.nod.xml``: one node ``r<k>`` where arm ``k`` meets the ring, one ``o<k>`` at
  each arm's end, and a ring node ``x<j>`` at each of ``ring_nodes`` (no arm there);
- ``<name>.edg.xml``: approach ``a<k>_in`` and exit ``a<k>_out`` of arm ``k`` (only one
  of them for an entry-only or exit-only arm, see ``arm_kinds``), ring edges ``ring<m>``
  as circular arcs between consecutive ring nodes, and an explicit ``<roundabout>``
  element;
- ``<name>.net.xml``: the network built by the ``netconvert`` of the ``eclipse-sumo``
  wheel (shipped, and checked against a rebuild by the tests);
- ``<name>.<density>.rou.xml``: vehicle types with driver imperfection and one Poisson
  flow per origin-destination pair (every entry to every exit but its own).

Here ``k`` counts the arms counter-clockwise from the smallest angle in [0, 360) degrees:
these are names in the files only. The arm numbers of the map, routes and environment
(``r_<o>_<d>``, ``ego_route``) follow :mod:`predictor.roadmap`'s rule (counter-clockwise
from west), so ``a0_in`` (the arm at 0 degrees) is arm 2 of a four-arm roundabout aligned
with the axes.

The route generator (:func:`write_routes`) derives origins, destinations and paths from
the network's topology with sumolib, so it also works for a user's own roundabout net.

Rebuild every shipped scenario with ``python scripts/build_scenarios.py``.
"""

from __future__ import annotations

import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from roundabout_env.sumo_home import sumo_binary

SCENARIO_DIR = Path(__file__).resolve().parent

#: Vehicles per hour entering from each arm, by traffic density name.
DENSITIES: dict[str, float] = {"light": 150.0, "medium": 300.0, "dense": 450.0}


@dataclass(frozen=True)
class VehicleType:
    """A SUMO vehicle type (lengths m, speeds m/s, accelerations m/s^2).

    ``sigma`` is SUMO's Krauss driver imperfection (0 = perfect driver, 1 = worst);
    ``speed_factor`` is SUMO's distribution string of the desired speed relative to
    the limit, so drivers differ.
    """

    id: str
    probability: float
    length: float
    width: float
    accel: float
    decel: float
    max_speed: float
    sigma: float = 0.5
    tau: float = 1.0
    min_gap: float = 2.5
    speed_factor: str = "normc(1,0.1,0.8,1.2)"
    vclass: str = "passenger"
    gui_shape: str = "passenger"


#: The default traffic mix: mostly cars of different sizes, some vans and a few trucks.
DEFAULT_VTYPES: tuple[VehicleType, ...] = (
    VehicleType("car", 0.55, 4.5, 1.8, 2.6, 4.5, 50.0),
    VehicleType("compact", 0.2, 3.8, 1.7, 2.9, 4.8, 45.0, sigma=0.6),
    VehicleType("suv", 0.13, 5.0, 1.95, 2.3, 4.5, 50.0, sigma=0.4),
    VehicleType("van", 0.08, 6.0, 2.1, 1.8, 4.0, 40.0, vclass="delivery", gui_shape="delivery"),
    VehicleType(
        "truck",
        0.04,
        10.0,
        2.5,
        1.2,
        3.5,
        30.0,
        sigma=0.3,
        tau=1.5,
        vclass="truck",
        gui_shape="truck",
    ),
)


@dataclass(frozen=True)
class RoundaboutSpec:
    """Geometry and traffic of one generated roundabout scenario.

    Attributes:
        name: Scenario name (folder and file stem).
        description: One line for listings.
        radius: Ring radius, m, centre of the roundabout to the centre of the carriageway.
        arm_angles: Direction of each arm from the centre, degrees CCW from +x.
        ring_lanes: Lanes on the ring.
        arm_lanes: Lanes of each approach and each exit.
        approach_length: Length of each arm from the ring node outward, m.
        ring_speed: Speed limit on the ring, m/s.
        arm_speed: Speed limit on the arms, m/s.
        lane_width: Lane width, m.
        junction_radius: netconvert's turning radius at the ring nodes, m.
        vtypes: Traffic mix.
        arm_kinds: Per entry of ``arm_angles``: ``"both"`` (approach and exit),
            ``"entry"`` (approach only) or ``"exit"`` (exit only); empty: all ``"both"``.
        ring_nodes: Angles of extra ring nodes without an arm, degrees CCW from +x (each
            splits the ring edge it lies on).
    """

    name: str
    description: str
    radius: float
    arm_angles: tuple[float, ...]
    ring_lanes: int = 1
    arm_lanes: int = 1
    approach_length: float = 150.0
    ring_speed: float = 8.33
    arm_speed: float = 13.89
    lane_width: float = 3.5
    junction_radius: float = 4.0
    vtypes: tuple[VehicleType, ...] = field(default=DEFAULT_VTYPES)
    arm_kinds: tuple[str, ...] = ()
    ring_nodes: tuple[float, ...] = ()


SPECS: dict[str, RoundaboutSpec] = {
    spec.name: spec
    for spec in (
        RoundaboutSpec(
            "paper",
            "the paper's roundabout: single-lane ring of radius 25 m, four arms of 150 m",
            radius=25.0,
            arm_angles=(0.0, 90.0, 180.0, 270.0),
        ),
        RoundaboutSpec(
            "two-lane",
            "two-lane ring of radius 32 m, four two-lane arms of 150 m",
            radius=32.0,
            arm_angles=(0.0, 90.0, 180.0, 270.0),
            ring_lanes=2,
            arm_lanes=2,
            ring_speed=9.72,
            junction_radius=5.0,
        ),
        RoundaboutSpec(
            "three-arm",
            "single-lane ring of radius 20 m, three arms at uneven angles, 130 m long",
            radius=20.0,
            arm_angles=(15.0, 140.0, 255.0),
            approach_length=130.0,
            ring_speed=7.5,
        ),
    )
}


def _fmt(value: float) -> str:
    return f"{value:.2f}"


def _indent_write(root: ET.Element, path: Path) -> None:
    ET.indent(root, space="    ")
    tree = ET.ElementTree(root)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as handle:
        tree.write(handle, encoding="UTF-8", xml_declaration=True)
        handle.write(b"\n")


def write_plain_xml(spec: RoundaboutSpec, out_dir: Path) -> tuple[Path, Path]:
    """Write the nodes and edges files of ``spec`` into ``out_dir``; return their paths."""
    if len(spec.arm_angles) < 2:
        raise ValueError(f"scenario {spec.name!r}: a roundabout needs at least two arms")
    kinds = spec.arm_kinds or ("both",) * len(spec.arm_angles)
    if len(kinds) != len(spec.arm_angles) or not set(kinds) <= {"both", "entry", "exit"}:
        raise ValueError(
            f"scenario {spec.name!r}: arm_kinds must give 'both', 'entry' or 'exit' for each "
            f"arm angle, got {spec.arm_kinds}"
        )
    by_angle = sorted(zip((a % 360.0 for a in spec.arm_angles), kinds, strict=True))
    angles = [a for a, _ in by_angle]
    extra = sorted(a % 360.0 for a in spec.ring_nodes)
    if len(set(angles) | set(extra)) != len(angles) + len(extra):
        raise ValueError(
            f"scenario {spec.name!r}: two arms or ring nodes share an angle: "
            f"{spec.arm_angles} {spec.ring_nodes}"
        )
    nodes = ET.Element("nodes")
    edges = ET.Element("edges")
    r, far = spec.radius, spec.radius + spec.approach_length

    def ring_node(node_id: str, deg: float) -> None:
        phi = math.radians(deg)
        ET.SubElement(
            nodes,
            "node",
            id=node_id,
            x=_fmt(r * math.cos(phi)),
            y=_fmt(r * math.sin(phi)),
            type="priority",
            radius=_fmt(spec.junction_radius),
        )

    for k, deg in enumerate(angles):
        phi = math.radians(deg)
        ring_node(f"r{k}", deg)
        ET.SubElement(
            nodes,
            "node",
            id=f"o{k}",
            x=_fmt(far * math.cos(phi)),
            y=_fmt(far * math.sin(phi)),
            type="dead_end",
        )
    for j, deg in enumerate(extra):
        ring_node(f"x{j}", deg)
    for k, (_, kind) in enumerate(by_angle):
        arm = {
            "numLanes": str(spec.arm_lanes),
            "speed": _fmt(spec.arm_speed),
            "width": _fmt(spec.lane_width),
            "priority": "1",
        }
        if kind != "exit":
            ET.SubElement(edges, "edge", {"id": f"a{k}_in", "from": f"o{k}", "to": f"r{k}", **arm})
        if kind != "entry":
            ET.SubElement(edges, "edge", {"id": f"a{k}_out", "from": f"r{k}", "to": f"o{k}", **arm})
    ring_order = sorted(
        [(deg, f"r{k}") for k, deg in enumerate(angles)]
        + [(deg, f"x{j}") for j, deg in enumerate(extra)]
    )
    for m, (deg, node) in enumerate(ring_order):
        nxt = (m + 1) % len(ring_order)
        start = math.radians(deg)
        end = math.radians(ring_order[nxt][0])
        if end <= start:
            end += 2.0 * math.pi
        # the ring edges stop short of a node of no arm by its junction radius, so that
        # netconvert gives it a junction to drive through (two edges meeting end to end
        # would make a junction lane of length zero)
        trim = spec.junction_radius / r
        start += trim if node.startswith("x") else 0.0
        end -= trim if ring_order[nxt][1].startswith("x") else 0.0
        steps = max(4, math.ceil(math.degrees(end - start) / 3.0))
        shape = " ".join(
            f"{_fmt(r * math.cos(start + (end - start) * i / steps))},"
            f"{_fmt(r * math.sin(start + (end - start) * i / steps))}"
            for i in range(steps + 1)
        )
        ring = ET.SubElement(
            edges,
            "edge",
            {
                "id": f"ring{m}",
                "from": node,
                "to": ring_order[nxt][1],
                "numLanes": str(spec.ring_lanes),
                "speed": _fmt(spec.ring_speed),
                "width": _fmt(spec.lane_width),
                "priority": "2",
                "spreadType": "center",
                "shape": shape,
            },
        )
        if spec.ring_lanes > 1:
            # No lane changes on a multi-lane ring: SUMO keeps a car's distance along the
            # lane when it changes lane, so on curved lanes of different radii the car
            # would jump forward or back by up to a metre. Drivers pick their ring lane
            # at the entry (lane discipline, as spiral markings enforce).
            for i in range(spec.ring_lanes):
                ET.SubElement(
                    ring, "lane", index=str(i), changeLeft="authority", changeRight="authority"
                )
    ET.SubElement(
        edges,
        "roundabout",
        nodes=" ".join(node for _, node in ring_order),
        edges=" ".join(f"ring{m}" for m in range(len(ring_order))),
    )
    nod_path = out_dir / f"{spec.name}.nod.xml"
    edg_path = out_dir / f"{spec.name}.edg.xml"
    _indent_write(nodes, nod_path)
    _indent_write(edges, edg_path)
    return nod_path, edg_path


NETCONVERT_OPTIONS: tuple[str, ...] = (
    "--no-turnarounds",
    "true",
    "--junctions.corner-detail",
    "8",
    "--junctions.limit-turn-speed",
    "4.0",
    "--roundabouts.guess",
    "false",
    "--no-warnings",
    "true",
    "--output.original-names",
    "false",
)


def build_net(spec: RoundaboutSpec, out_dir: Path) -> Path:
    """Write the plain XML of ``spec`` and build ``<name>.net.xml`` with netconvert."""
    nod_path, edg_path = write_plain_xml(spec, out_dir)
    net_path = out_dir / f"{spec.name}.net.xml"
    cmd = [
        sumo_binary("netconvert"),
        "--node-files",
        nod_path.name,
        "--edge-files",
        edg_path.name,
        "--output-file",
        net_path.name,
        *NETCONVERT_OPTIONS,
    ]
    result = subprocess.run(cmd, cwd=out_dir, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"netconvert failed for {spec.name!r}: {result.stderr.strip()}")
    return net_path


def write_routes(
    net_file: Path,
    out_file: Path,
    vehicles_per_hour_per_arm: float,
    vtypes: tuple[VehicleType, ...] = DEFAULT_VTYPES,
    end: float = 86400.0,
) -> Path:
    """Write a routes file of Poisson flows between every entry and every other exit.

    Origins and destinations come from the net's topology: the routes start on the
    fringe edges that lead into the roundabout and end on the fringe edges that lead
    out of it; the path is sumolib's shortest path. U-turns (leaving by the arm one
    entered from) are left out. Each arm's demand is split evenly over its
    destinations.

    Args:
        net_file: A SUMO ``.net.xml`` containing a roundabout.
        out_file: Where to write the ``.rou.xml``.
        vehicles_per_hour_per_arm: Mean demand entering from each arm, veh/h.
        vtypes: The traffic mix, drawn per vehicle by SUMO.
        end: End of the flows, s.
    """
    from predictor.roadmap import load_sumo_net  # local: keeps this module light

    if vehicles_per_hour_per_arm <= 0:
        raise ValueError(
            f"vehicles per hour per arm must be positive, got {vehicles_per_hour_per_arm}"
        )
    road = load_sumo_net(net_file)
    root = ET.Element("routes")
    dist = ET.SubElement(root, "vTypeDistribution", id="mixed")
    for vt in vtypes:
        ET.SubElement(
            dist,
            "vType",
            id=vt.id,
            probability=f"{vt.probability:g}",
            length=f"{vt.length:g}",
            width=f"{vt.width:g}",
            accel=f"{vt.accel:g}",
            decel=f"{vt.decel:g}",
            maxSpeed=f"{vt.max_speed:g}",
            sigma=f"{vt.sigma:g}",
            tau=f"{vt.tau:g}",
            minGap=f"{vt.min_gap:g}",
            speedFactor=vt.speed_factor,
            vClass=vt.vclass,
            guiShape=vt.gui_shape,
        )
    od = road.od_routes()
    by_origin: dict[int, list[tuple[int, tuple[str, ...]]]] = {}
    for (o, d), edges in sorted(od.items()):
        by_origin.setdefault(o, []).append((d, edges))
    for o, dests in by_origin.items():
        for d, edges in dests:
            ET.SubElement(root, "route", id=f"r_{o}_{d}", edges=" ".join(edges))
    for o, dests in sorted(by_origin.items()):
        rate = vehicles_per_hour_per_arm / 3600.0 / len(dests)
        for d, _ in dests:
            ET.SubElement(
                root,
                "flow",
                id=f"f_{o}_{d}",
                type="mixed",
                route=f"r_{o}_{d}",
                begin="0",
                end=f"{end:g}",
                period=f"exp({rate:.6f})",
                departLane="best",
                departSpeed="desired",
                departPos="base",
            )
    _indent_write(root, out_file)
    return out_file


def build_scenario(spec: RoundaboutSpec, out_dir: Path) -> list[Path]:
    """Build the net and one routes file per density of ``spec`` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    net = build_net(spec, out_dir)
    written = [out_dir / f"{spec.name}.nod.xml", out_dir / f"{spec.name}.edg.xml", net]
    for density, vph in DENSITIES.items():
        written.append(
            write_routes(net, out_dir / f"{spec.name}.{density}.rou.xml", vph, spec.vtypes)
        )
    return written


def main(argv: list[str] | None = None) -> int:
    """Rebuild the shipped scenarios (all, or the names given) in place."""
    names = (argv if argv is not None else sys.argv[1:]) or list(SPECS)
    for name in names:
        if name not in SPECS:
            print(f"error: unknown scenario {name!r}; known: {', '.join(SPECS)}", file=sys.stderr)
            return 2
        for path in build_scenario(SPECS[name], SCENARIO_DIR / name):
            print(path.relative_to(SCENARIO_DIR.parent.parent))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
