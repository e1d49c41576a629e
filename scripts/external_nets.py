"""Acceptance nets for "the env works on roundabout nets generated outside the repository".

The three SUMO roundabouts written here are built the way an outside user builds a net:
plain ``.nod.xml`` / ``.edg.xml`` written directly (string templates) and then SUMO's
``netconvert``. Nothing of the project's own generator (``roundabout_env.scenarios.build``)
or of ``predictor`` is used; the only project import is
:func:`roundabout_env.sumo_home.sumo_binary`, which finds the ``netconvert`` of the
``eclipse-sumo`` wheel that users get SUMO from. The nets deliberately differ from the
generator's style: street-name ids (``mill_lane_in``, ``n_ring_2``, ring edges
``c_<from>_<to>``), rings drawn as polygons (coarse shape points, or straight edges
between extra ring nodes of no arm), roundabouts declared with ``<roundabout>`` or left to
``netconvert --roundabouts.guess``, arms of different lengths, lane counts and speed
limits at irregular angles, approaches made of two edges in series, and centres away from
the origin.

Rebuild (the folder is created; existing files are overwritten)::

    python scripts/external_nets.py /tmp/external-nets

It prints each netconvert command and stops with an error if one fails or builds no
roundabout. It writes ``OUTDIR/<name>.nod.xml``, ``<name>.edg.xml`` and ``<name>.net.xml``
for each net, plus ``OUTDIR/ext5.rou.xml``. Every approach is at least 150 m from its ring
node (so an ego can start 100 m before the ring). The nets:

``ext3``
    Three arms (23, 141, 258 degrees CCW from +x), one ring lane of radius 18 m (lane
    centre: the ring line is drawn at the inner kerb, 16.25 m, with netconvert's default
    right-hand lane spread), ring edges with shape points every 20 degrees, an explicit
    ``<roundabout>``, centre at (1200, -340) kept by ``--offset.disable-normalization``.
    Approaches 165, 210, 170 m at 50, 60, 40 km/h; ring 25 km/h; junction radius 4 m. No
    routes file: the env generates the traffic from the topology.
``ext5``
    Five arms (8, 77, 149, 216, 291 degrees), one ring lane of radius 26 m (centreline
    drawn, ``spreadType="center"``), ring edges with shape points every 6 degrees, the
    roundabout left to ``--roundabouts.guess true`` (netconvert normalises the offset).
    The 77-degree arm (``elm_avenue``) is two edges each way, split at a priority node
    80 m from the ring where the limit drops from 70 to 50 km/h. Approaches 165 to 230 m;
    ring 30 km/h. ``ext5.rou.xml`` is the user's own traffic: a ``vTypeDistribution`` of
    cars 77 %, vans 12 %, trucks (12 m) 8 % and buses 3 %, and a ``<flow from= to=>``
    (SUMO routes it) per origin and destination with uneven turning shares, 260 to
    340 veh/h per arm, ``departLane="best"``, ``departSpeed="max"``.
``ext6``
    Six arms (14, 73, 131, 192, 246, 307 degrees), two ring lanes (carriageway centre at
    35 m), the ring a polygon of straight two-lane edges through the six arm nodes and
    six ring nodes of no arm (each 30 % into the gap after an arm, so the longer straight
    lies before the next exit), declared with ``<roundabout>``. Three arms have two-lane
    approaches and exits; the 246-degree arm (``airport_road``) is two edges in series
    (split 80 m out). Approaches 165 to 240 m at 40 to 70 km/h; ring 35 km/h; junction
    radius 3 m. No routes file.

    The ring's lanes: netconvert feeds every exit from the outer ring lane only, so a car
    on the inner lane has to change right before its exit. Forbidding ring lane changes
    (as the project's generator does) leaves the inner lane unused by SUMO's lane choice;
    feeding two-lane exits from both ring lanes (a connections file) gave junction
    collisions where the inner lane's exit crosses the outer lane. So changes to the right
    are allowed on the ring edges and changes to the left are not (``changeLeft``:
    emergency vehicles only), and the junction radius is 3 m rather than 6 m, which leaves
    more straight ring edge to change lanes on (with 6 m and SUMO's 3 s lane changes, a
    junction collision within 30 min at the env's medium density, and a gridlock at
    dense).
"""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from roundabout_env.sumo_home import sumo_binary


def kmh(v: float) -> float:
    """km/h to m/s."""
    return v / 3.6


@dataclass(frozen=True)
class Street:
    """One two-way arm: ``name`` gives the ids, ``bearing`` is degrees CCW from +x."""

    name: str
    bearing: float
    length: float  # from the ring node to the far end, m
    speed_kmh: float
    lanes: int = 1
    split_at: float | None = None  # an intermediate node this far from the ring node, m
    outer_speed_kmh: float | None = None  # limit beyond the split


@dataclass(frozen=True)
class Design:
    """A roundabout as a user would describe it."""

    name: str
    centre: tuple[float, float]
    radius: float  # carriageway centre, m
    ring_lanes: int
    ring_speed_kmh: float
    streets: tuple[Street, ...]
    style: str  # "shape": ring edges with shape points; "polygon": straight edges
    shape_step_deg: float = 10.0
    declare: bool = True  # write a <roundabout> element (else netconvert guesses)
    spread_center: bool = True
    lane_width: float = 3.5
    junction_radius: float = 5.0
    keep_offset: bool = False
    # lane changes on a multi-lane ring: "any", "right" (towards the exits only), "none"
    ring_lane_changes: str = "any"
    # polygon style: where the node of no arm lies in each gap (fraction from the arm
    # upstream); below 0.5 leaves the longer straight before the next exit, for lane changes
    mid_node_at: float = 0.5


EXT3 = Design(
    name="ext3",
    centre=(1200.0, -340.0),
    radius=18.0,
    ring_lanes=1,
    ring_speed_kmh=25.0,
    streets=(
        Street("mill_lane", 23.0, 165.0, 50.0),
        Street("church_street", 141.0, 210.0, 60.0),
        Street("quarry_road", 258.0, 170.0, 40.0),
    ),
    style="shape",
    shape_step_deg=20.0,
    declare=True,
    spread_center=False,
    lane_width=3.5,
    junction_radius=4.0,
    keep_offset=True,
)

EXT5 = Design(
    name="ext5",
    centre=(300.0, 250.0),
    radius=26.0,
    ring_lanes=1,
    ring_speed_kmh=30.0,
    streets=(
        Street("station_road", 8.0, 175.0, 50.0),
        Street("elm_avenue", 77.0, 230.0, 50.0, split_at=80.0, outer_speed_kmh=70.0),
        Street("market_street", 149.0, 165.0, 40.0),
        Street("bypass_link", 216.0, 200.0, 60.0),
        Street("school_lane", 291.0, 185.0, 50.0),
    ),
    style="shape",
    shape_step_deg=6.0,
    declare=False,
    spread_center=True,
    lane_width=3.3,
    junction_radius=5.0,
)

EXT6 = Design(
    name="ext6",
    centre=(-80.0, 510.0),
    radius=35.0,
    ring_lanes=2,
    ring_speed_kmh=35.0,
    streets=(
        Street("ring_road_east", 14.0, 240.0, 70.0, lanes=2),
        Street("canal_street", 73.0, 165.0, 40.0),
        Street("north_parade", 131.0, 190.0, 50.0, lanes=2),
        Street("depot_access", 192.0, 170.0, 40.0),
        Street("airport_road", 246.0, 220.0, 50.0, lanes=2, split_at=80.0, outer_speed_kmh=70.0),
        Street("hill_view", 307.0, 175.0, 50.0),
    ),
    style="polygon",
    declare=True,
    spread_center=True,
    lane_width=3.25,
    junction_radius=3.0,
    ring_lane_changes="right",
    mid_node_at=0.3,
)

DESIGNS = (EXT3, EXT5, EXT6)


def _pt(design: Design, radius: float, deg: float) -> tuple[float, float]:
    cx, cy = design.centre
    a = math.radians(deg)
    return cx + radius * math.cos(a), cy + radius * math.sin(a)


def _xy(p: tuple[float, float]) -> str:
    return f"{p[0]:.2f},{p[1]:.2f}"


def write_plain(design: Design, out: Path) -> tuple[Path, Path]:
    """Write ``<name>.nod.xml`` and ``<name>.edg.xml``; return their paths."""
    # where the drawn ring line lies: its centreline, or the inner kerb for right spread
    line_r = design.radius
    if not design.spread_center:
        line_r -= design.ring_lanes * design.lane_width / 2.0
    nodes: list[str] = []
    edges: list[str] = []
    # ring corners: the arm nodes, plus (polygon style) one node midway in every gap
    corners: list[tuple[float, str]] = []
    streets = sorted(design.streets, key=lambda s: s.bearing % 360.0)
    for i, st in enumerate(streets):
        corners.append((st.bearing % 360.0, f"n_ring_{i}"))
    if design.style == "polygon":
        mids = []
        for i, st in enumerate(streets):
            nxt = streets[(i + 1) % len(streets)].bearing % 360.0
            if nxt <= st.bearing % 360.0:
                nxt += 360.0
            mid = st.bearing % 360.0 + design.mid_node_at * (nxt - st.bearing % 360.0)
            mids.append((mid % 360.0, f"n_ring_{i}m"))
        corners = sorted(corners + mids)
    for deg, nid in corners:
        x, y = _pt(design, line_r, deg)
        nodes.append(
            f'  <node id="{nid}" x="{x:.2f}" y="{y:.2f}" type="priority" '
            f'radius="{design.junction_radius:g}"/>'
        )
    for i, st in enumerate(streets):
        ring_node = f"n_ring_{i}"
        far = _pt(design, design.radius + st.length, st.bearing)
        nodes.append(f'  <node id="n_{st.name}_end" x="{far[0]:.2f}" y="{far[1]:.2f}"/>')
        common = f'numLanes="{st.lanes}" width="{design.lane_width:g}" priority="3"'
        near_speed = f'speed="{kmh(st.speed_kmh):.2f}"'
        if st.split_at is None:
            edges.append(
                f'  <edge id="{st.name}_in" from="n_{st.name}_end" to="{ring_node}" '
                f"{near_speed} {common}/>"
            )
            edges.append(
                f'  <edge id="{st.name}_out" from="{ring_node}" to="n_{st.name}_end" '
                f"{near_speed} {common}/>"
            )
        else:
            gate = _pt(design, design.radius + st.split_at, st.bearing)
            nodes.append(
                f'  <node id="n_{st.name}_gate" x="{gate[0]:.2f}" y="{gate[1]:.2f}" '
                'type="priority"/>'
            )
            far_speed = f'speed="{kmh(st.outer_speed_kmh or st.speed_kmh):.2f}"'
            edges += [
                f'  <edge id="{st.name}_far_in" from="n_{st.name}_end" to="n_{st.name}_gate" '
                f"{far_speed} {common}/>",
                f'  <edge id="{st.name}_in" from="n_{st.name}_gate" to="{ring_node}" '
                f"{near_speed} {common}/>",
                f'  <edge id="{st.name}_out" from="{ring_node}" to="n_{st.name}_gate" '
                f"{near_speed} {common}/>",
                f'  <edge id="{st.name}_far_out" from="n_{st.name}_gate" to="n_{st.name}_end" '
                f"{far_speed} {common}/>",
            ]
    ring_ids: list[str] = []
    spread = ' spreadType="center"' if design.spread_center else ""
    for k, (deg, nid) in enumerate(corners):
        deg2, nid2 = corners[(k + 1) % len(corners)]
        if deg2 <= deg:
            deg2 += 360.0
        eid = f"c_{nid.removeprefix('n_ring_')}_{nid2.removeprefix('n_ring_')}"
        ring_ids.append(eid)
        shape = ""
        if design.style == "shape":
            n = max(1, math.ceil((deg2 - deg) / design.shape_step_deg))
            pts = [_pt(design, line_r, deg + (deg2 - deg) * j / n) for j in range(n + 1)]
            shape = f' shape="{" ".join(_xy(p) for p in pts)}"'
        edge = (
            f'  <edge id="{eid}" from="{nid}" to="{nid2}" numLanes="{design.ring_lanes}" '
            f'speed="{kmh(design.ring_speed_kmh):.2f}" width="{design.lane_width:g}" '
            f'priority="5"{spread}{shape}'
        )
        if design.ring_lane_changes == "any" or design.ring_lanes == 1:
            edges.append(edge + "/>")
        else:
            # only emergency vehicles may change lanes against the markings
            right = ' changeRight="emergency"' if design.ring_lane_changes == "none" else ""
            edges.append(edge + ">")
            edges += [
                f'    <lane index="{i}" changeLeft="emergency"{right}/>'
                for i in range(design.ring_lanes)
            ]
            edges.append("  </edge>")
    if design.declare:
        edges.append(
            f'  <roundabout nodes="{" ".join(nid for _, nid in corners)}" '
            f'edges="{" ".join(ring_ids)}"/>'
        )
    out.mkdir(parents=True, exist_ok=True)
    nod = out / f"{design.name}.nod.xml"
    edg = out / f"{design.name}.edg.xml"
    head = '<?xml version="1.0" encoding="UTF-8"?>\n'
    nod.write_text(head + "<nodes>\n" + "\n".join(nodes) + "\n</nodes>\n")
    edg.write_text(head + "<edges>\n" + "\n".join(edges) + "\n</edges>\n")
    return nod, edg


def netconvert(design: Design, out: Path) -> Path:
    """Build ``<name>.net.xml`` from the plain files; raise SystemExit if netconvert fails."""
    nod, edg = write_plain(design, out)
    net = out / f"{design.name}.net.xml"
    cmd = [
        sumo_binary("netconvert"),
        "--node-files",
        str(nod),
        "--edge-files",
        str(edg),
        "--output-file",
        str(net),
        "--no-turnarounds",
        "true",
        "--junctions.corner-detail",
        "5",
        "--roundabouts.guess",
        "false" if design.declare else "true",
    ]
    if design.keep_offset:
        cmd += ["--offset.disable-normalization", "true"]
    print("$", " ".join(cmd), flush=True)
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if result.stdout.strip():
        print(result.stdout.strip())
    if result.stderr.strip():
        print(result.stderr.strip(), file=sys.stderr)
    if result.returncode != 0 or not net.is_file():
        raise SystemExit(f"netconvert failed for {design.name} (exit {result.returncode})")
    if "<roundabout " not in net.read_text():
        raise SystemExit(f"netconvert built no roundabout for {design.name}")
    return net


#: ext5's traffic: (id, share, vClass, length, width, accel, decel, maxSpeed, sigma, tau).
EXT5_TYPES = (
    ("commuter_car", 0.77, "passenger", 4.6, 1.8, 2.6, 4.5, 50.0, 0.5, 1.0),
    ("delivery_van", 0.12, "delivery", 6.5, 2.1, 1.8, 4.0, 36.0, 0.4, 1.1),
    ("lorry", 0.08, "truck", 12.0, 2.55, 1.0, 3.5, 25.0, 0.3, 1.5),
    ("city_bus", 0.03, "bus", 12.0, 2.55, 1.1, 3.5, 22.0, 0.2, 1.4),
)

#: ext5 demand, veh/h entering from each street, and turning shares by destination.
EXT5_DEMAND = {
    "station_road": (
        320.0,
        {"elm_avenue": 4, "market_street": 3, "bypass_link": 2, "school_lane": 1},
    ),
    "elm_avenue": (
        340.0,
        {"market_street": 2, "bypass_link": 4, "school_lane": 2, "station_road": 2},
    ),
    "market_street": (
        260.0,
        {"bypass_link": 3, "school_lane": 2, "station_road": 3, "elm_avenue": 2},
    ),
    "bypass_link": (
        300.0,
        {"school_lane": 2, "station_road": 3, "elm_avenue": 4, "market_street": 1},
    ),
    "school_lane": (
        280.0,
        {"station_road": 2, "elm_avenue": 3, "market_street": 2, "bypass_link": 3},
    ),
}


def write_ext5_routes(out: Path, end: float = 3600.0) -> Path:
    """Write ``ext5.rou.xml``: the user's vehicle types and flows between the arms."""
    streets = {st.name: st for st in EXT5.streets}
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', "<routes>"]
    lines.append('  <vTypeDistribution id="town_mix">')
    for vid, share, vclass, length, width, accel, decel, vmax, sigma, tau in EXT5_TYPES:
        lines.append(
            f'    <vType id="{vid}" probability="{share:g}" vClass="{vclass}" '
            f'length="{length:g}" width="{width:g}" accel="{accel:g}" decel="{decel:g}" '
            f'maxSpeed="{vmax:g}" sigma="{sigma:g}" tau="{tau:g}" '
            f'speedFactor="normc(1,0.08,0.8,1.2)" guiShape="{vclass}"/>'
        )
    lines.append("  </vTypeDistribution>")

    def first_in(st: Street) -> str:
        return f"{st.name}_far_in" if st.split_at is not None else f"{st.name}_in"

    def last_out(st: Street) -> str:
        return f"{st.name}_far_out" if st.split_at is not None else f"{st.name}_out"

    for origin, (vph, shares) in EXT5_DEMAND.items():
        total = sum(shares.values())
        for dest, share in shares.items():
            rate = vph * share / total / 3600.0  # insertion probability per second
            lines.append(
                f'  <flow id="{origin}_to_{dest}" type="town_mix" begin="0" end="{end:g}" '
                f'probability="{rate:.5f}" from="{first_in(streets[origin])}" '
                f'to="{last_out(streets[dest])}" departLane="best" departSpeed="max"/>'
            )
    lines.append("</routes>")
    path = out / "ext5.rou.xml"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    """Build the three nets (and ext5's routes) into the folder given."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or args[0].startswith("-"):
        print("usage: python scripts/external_nets.py OUTDIR", file=sys.stderr)
        return 2
    out = Path(args[0])
    for design in DESIGNS:
        print(netconvert(design, out))
    print(write_ext5_routes(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
