"""A SUMO net with a roundabout from an OpenStreetMap extract (``roundabout net from-osm``).

:func:`net_from_osm` runs the ``netconvert`` of the ``eclipse-sumo`` wheel (nothing to
install, no ``SUMO_HOME`` to set) on an OSM XML file, for example one exported from
openstreetmap.org around a roundabout, and checks that the result holds a roundabout the
rest of the project can use: :func:`predictor.roadmap.load_sumo_net` reads it (a ring
and at least two arms), :meth:`~predictor.roadmap.RoadMap.od_routes` gives at least one
route from an entry to another arm's exit, and the ring circulates counter-clockwise
(the project simulates right-hand traffic; a clockwise ring is an extract from a
left-hand-traffic country, or a ring way drawn against its ``oneway``).

netconvert's options (:data:`NETCONVERT_OPTIONS`), each tried on OSM extracts drawn for
the purpose (``tests/test_osm.py`` builds them):

- ``--type-files`` the wheel's ``data/typemap/osmNetconvert.typ.xml``: the road classes
  (lanes, speeds, who may drive there) of netconvert's car import, named explicitly so
  the import is the documented one.
- ``--keep-edges.by-vclass passenger``: only roads cars may use; footways, cycleways,
  rails and service roads (parking aisles) go. Not ``--remove-edges.isolated``: it takes
  a chain of roads from one dead end to another for an isolated road, and a roundabout
  with two arms whose far ends are dead ends (as at the edge of an extract) is one: it
  removed the whole roundabout (tried). Bits of road left unconnected stay in the net;
  the map calls them ``other`` lanes and no route uses them.
- ``--roundabouts.guess true`` (netconvert's default, said explicitly): a way tagged
  ``junction=roundabout`` is imported as a roundabout anyway; guessing also finds a ring
  of one-way roads that lacks the tag (without it such a ring gives no ``<roundabout>``).
- ``--osm.extra-attributes junction``: ring edges keep their ``junction`` tag as a
  parameter, so that a tagged roundabout is preferred to a guessed one (see below).
- ``--no-turnarounds``: no U-turn at the arms' dead ends. With U-turns a dead-end arm's
  exit leads only into its approach, so ``od_routes`` starts every route on the exit
  edge of its origin arm, drives out to the dead end and turns (tried: every route).
- ``--geometry.remove``: a road split into several ways that differ in nothing that
  matters to traffic (a name, a surface) becomes one edge, so such an arm is one approach
  edge of its full length; ring nodes where no arm joins go too. Ways of different speed
  limits stay two edges (``od_routes`` then starts the route on the outer one).
- ``--junctions.join``: the node clusters by which OSM draws one crossing of dual
  carriageways become one junction. Ring nodes are not joined (tried: entry and exit
  nodes 4.7 m apart on a ring of 12 m stay apart).
- ``--tls.discard-simple``: a traffic light at a node that only continues a road (a
  signalised pedestrian crossing on an arm) is dropped, so the node and the split of the
  arm into two edges go too; ``--tls.guess false`` (the default, said explicitly): no
  traffic lights where OSM has none.
- ``--output.original-names true``: every edge keeps the OSM way ids it was made of as
  its ``origId`` parameter; the roundabout is chosen and reported by way id.
  ``--output.street-names true``: and its OSM ``name``, to report the ring's name.

Left at netconvert's defaults on purpose: no ``--osm.sidewalks``, ``--osm.bike-access``
or ``--osm.lane-access`` (they would put sidewalks, bike and bus lanes on the roads, as
lane 0 of an edge, where the map and the env expect cars), no ``--lefthand``, one-way
roads centred on their OSM line (so the ring's radius is the one drawn).

What the net is like: metres of netconvert's UTM projection, shifted so that the net's
lower left corner is 0, 0; north is +y up to the UTM grid's convergence (about 1.5
degrees at 48 N, 11 E), which turns the arms' angles that much. Speed limits are OSM's
``maxspeed``, else the type map's for the road class (27.78 m/s for ``secondary``, 22.22
m/s for ``tertiary``, on the ring too): faster than the shipped scenarios' 13.89 m/s.

Which roundabout: an extract may hold several, and :func:`predictor.roadmap.load_sumo_net`
uses the first ``<roundabout>`` of the net. By default that is the first one made from
ways tagged ``junction=roundabout`` (else the first netconvert guessed), in netconvert's
order; ``roundabout=WAY`` (``--roundabout WAY`` on the command line) picks the one whose
ring holds the OSM way ``WAY``: its ``<roundabout>`` is moved to the front of the net
file. :func:`net_roundabouts` lists them all, in the file's order.

Every error is an :class:`OsmImportError` (or the project's ``OutputPathError`` and
``SumoNotFoundError``) naming the file, and never leaves a partly written output nor
touches an existing one: the net is built in a temporary folder beside ``out_file`` and
renamed onto it once checked.
"""

from __future__ import annotations

import contextlib
import gzip
import itertools
import os
import re
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np

from roundabout_env.sumo_home import SumoNotFoundError, sumo_binary, sumo_home

if TYPE_CHECKING:
    from predictor.roadmap import RoadMap

#: netconvert's options besides the input, output and type map (see the module doc).
NETCONVERT_OPTIONS: tuple[str, ...] = (
    "--keep-edges.by-vclass", "passenger",
    "--roundabouts.guess", "true",
    "--osm.extra-attributes", "junction",
    "--no-turnarounds", "true",
    "--geometry.remove", "true",
    "--junctions.join", "true",
    "--tls.discard-simple", "true",
    "--tls.guess", "false",
    "--output.original-names", "true",
    "--output.street-names", "true",
)  # fmt: skip

#: The type map of netconvert's car import, relative to SUMO's home.
TYPEMAP = Path("data") / "typemap" / "osmNetconvert.typ.xml"

#: How many lines of netconvert's messages an error shows.
_ERROR_LINES = 3


class OsmImportError(ValueError):
    """An OSM file that cannot be read or converted, or whose net has no usable roundabout."""


@dataclass(frozen=True)
class NetRoundabout:
    """One ``<roundabout>`` of a net built from OSM.

    Attributes:
        edges: Its ring edges, as the net names them.
        ways: The OSM way ids its ring edges were made from, in order of first appearance.
        name: The ring road's name in OSM (``""`` if none).
        tagged: Whether its ways are tagged ``junction=roundabout`` (else netconvert
            guessed it).
    """

    edges: tuple[str, ...]
    ways: tuple[str, ...]
    name: str
    tagged: bool

    def describe(self) -> str:
        """``OSM way 101 'Ring'`` (``ways 101, 102``; ``guessed`` if untagged)."""
        label = ("OSM way " if len(self.ways) == 1 else "OSM ways ") + ", ".join(self.ways)
        if self.name:
            label += f" {self.name!r}"
        return label if self.tagged else f"{label} (guessed)"


def typemap_file() -> Path:
    """The OSM type map of netconvert's car import, in the SUMO home found for the wheel."""
    path = sumo_home() / TYPEMAP
    if not path.is_file():
        raise SumoNotFoundError(f"SUMO's OSM type map {path} is missing (a broken SUMO install)")
    return path


def net_from_osm(
    osm_file: str | Path,
    out_file: str | Path,
    *,
    roundabout: str | int | None = None,
) -> Path:
    """Convert the OSM extract ``osm_file`` into the SUMO net ``out_file``, with a roundabout.

    Args:
        osm_file: An OSM XML file (``.osm``, as openstreetmap.org exports it).
        out_file: The net to write (``.net.xml``, or ``.net.xml.gz`` compressed); an
            existing file is replaced only once the new net is built and checked.
        roundabout: The OSM way id of (a way of) the ring of the roundabout to use, if the
            extract holds several; default: the first tagged ``junction=roundabout``, else
            the first netconvert guessed (see the module doc).

    Returns:
        ``out_file``: its first ``<roundabout>`` is the chosen one, which
        :func:`predictor.roadmap.load_sumo_net` reads.

    Raises:
        OsmImportError: ``osm_file`` is missing, unreadable or not OSM XML; netconvert
            fails on it (its last messages are in the error); the net has no roundabout,
            none of the way ``roundabout``, or one with fewer than two arms, no route
            between them, or that circulates clockwise; ``out_file`` is not an XML name.
        OutputPathError: ``out_file`` cannot be written (checked before any work).
        SumoNotFoundError: netconvert or its type map is missing.
    """
    from predictor.tracks import check_writable

    osm, out = Path(osm_file), Path(out_file)
    _check_osm_file(osm)
    if not (out.name.endswith(".xml") or out.name.endswith(".xml.gz")):
        raise OsmImportError(f"{out}: a SUMO net is written as .net.xml (or .net.xml.gz)")
    check_writable(out)
    way = None if roundabout is None else str(roundabout).strip()
    with _atomic_net(out) as tmp:
        _run_netconvert(osm, tmp)
        chosen = _choose_roundabout(osm, tmp, way)
        _check_usable(osm, tmp, chosen.describe())
    return out


def net_roundabouts(net_file: str | Path) -> list[NetRoundabout]:
    """The ``<roundabout>`` elements of a net built from OSM, in the file's order."""
    names: dict[str, str] = {}
    ways: dict[str, list[str]] = {}
    tagged: dict[str, bool] = {}
    rings: list[tuple[str, ...]] = []
    depth = 0
    with _open_net(Path(net_file), "r") as handle:
        for event, elem in ET.iterparse(handle, events=("start", "end")):
            depth += 1 if event == "start" else -1
            if event == "start" or depth != 1:
                continue  # the net's own elements (edges, junctions, ...) at their end
            if elem.tag == "edge" and elem.get("function") != "internal":
                eid = elem.get("id", "")
                params = {p.get("key"): p.get("value", "") for p in elem.findall("param")}
                names[eid] = elem.get("name", "")
                ways[eid] = (params.get("origId") or eid.split("#")[0].lstrip("-")).split()
                tagged[eid] = params.get("junction") == "roundabout"
            elif elem.tag == "roundabout":
                rings.append(tuple(elem.get("edges", "").split()))
            elem.clear()  # a big net is read in little memory
    found = []
    for edges in rings:
        order = [w for e in edges for w in ways.get(e, [])]
        ring_names = sorted({names.get(e, "") for e in edges} - {""})
        found.append(
            NetRoundabout(
                edges=edges,
                ways=tuple(dict.fromkeys(order)),
                name=" / ".join(ring_names),
                tagged=any(tagged.get(e, False) for e in edges),
            )
        )
    return found


# ------------------------------------------------------------------------- helpers
def _check_osm_file(osm: Path) -> None:
    """An OsmImportError unless ``osm`` is a readable file whose XML root is ``<osm>``."""
    if not osm.exists():
        raise OsmImportError(f"{osm}: OSM file not found")
    if not osm.is_file():
        raise OsmImportError(f"{osm}: OSM file is not a file")
    if not os.access(osm, os.R_OK):
        raise OsmImportError(f"{osm}: OSM file is not readable (permission denied)")
    if osm.name.endswith(".gz"):
        return  # netconvert reads it; its errors name the file
    try:
        with osm.open("rb") as handle:
            _, root = next(ET.iterparse(handle, events=("start",)))
    except ET.ParseError as exc:
        raise OsmImportError(f"{osm}: not an OSM XML file ({exc})") from None
    except StopIteration:  # pragma: no cover - iterparse raises ParseError on no root
        raise OsmImportError(f"{osm}: not an OSM XML file (empty)") from None
    if root.tag != "osm":
        raise OsmImportError(f"{osm}: not an OSM XML file (its root element is <{root.tag}>)")


@contextlib.contextmanager
def _atomic_net(out: Path) -> Iterator[Path]:
    """A path to build the net at; it replaces ``out`` when the block ends normally.

    The path is in a fresh folder beside ``out`` (so the rename is atomic) and has
    ``out``'s name (so netconvert compresses a ``.gz`` name); the folder goes in any case.
    The new file gets the old file's permissions. A device such as ``/dev/null`` is
    written through.
    """
    real = Path(os.path.realpath(out))
    direct = real.exists() and not real.is_file()
    folder = Path(tempfile.mkdtemp(prefix=f".{real.name}.", dir=None if direct else real.parent))
    try:
        tmp = folder / real.name
        yield tmp
        if direct:
            shutil.copyfile(tmp, real)
            return
        if real.exists():
            os.chmod(tmp, os.stat(real).st_mode & 0o7777)
        os.replace(tmp, real)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _run_netconvert(osm: Path, net: Path) -> None:
    home = sumo_home()
    cmd = [
        sumo_binary("netconvert"),
        "--osm-files", os.fspath(osm),
        "--type-files", str(typemap_file()),
        "--output-file", str(net),
        *NETCONVERT_OPTIONS,
    ]  # fmt: skip
    env = dict(os.environ, SUMO_HOME=str(home))
    proj = home / "data" / "proj"
    if proj.is_dir() and not (env.get("PROJ_DATA") or env.get("PROJ_LIB")):
        env["PROJ_DATA"] = env["PROJ_LIB"] = str(proj)  # the projection's data (UTM)
    result = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    if result.returncode != 0 or not net.is_file():
        raise OsmImportError(f"{osm}: netconvert could not convert it: {_last_messages(result)}")


def _last_messages(result: subprocess.CompletedProcess[str]) -> str:
    """The last error lines of netconvert (its last lines if none says ``Error``), on one line."""
    lines = [ln.strip() for ln in result.stderr.splitlines() if ln.strip()]
    lines = [ln for ln in lines if not ln.startswith("Quitting")]
    first_error = next((i for i, ln in enumerate(lines) if ln.startswith("Error")), None)
    shown = lines[first_error:] if first_error is not None else lines
    text = " ".join(shown[-_ERROR_LINES:]) or f"exit status {result.returncode}, no message"
    return text


def _choose_roundabout(osm: Path, net: Path, way: str | None) -> NetRoundabout:
    """Put the chosen roundabout's ``<roundabout>`` first in ``net`` (see the module doc)."""
    found = net_roundabouts(net)
    if not found:
        raise OsmImportError(
            f"{osm}: the net has no roundabout: no way tagged junction=roundabout, and no "
            "ring of one-way roads for netconvert to guess, among the roads cars may use "
            "(a highway=mini_roundabout node is not a ring)"
        )
    if way is None:
        chosen = next((i for i, rb in enumerate(found) if rb.tagged), 0)
    else:
        matches = [i for i, rb in enumerate(found) if way in rb.ways]
        if not matches:
            listed = "; ".join(rb.describe() for rb in found)
            raise OsmImportError(
                f"{osm}: no roundabout of OSM way {way} in the net; its roundabouts: {listed}"
            )
        chosen = matches[0]
    if chosen == 0:
        return found[0]
    with _open_net(net, "r") as handle:
        text = handle.read()
    spans = [m.span() for m in re.finditer(r"[ \t]*<roundabout\b[^>]*/>[ \t]*\r?\n?", text)]
    if len(spans) != len(found):  # pragma: no cover - netconvert writes one per line
        raise RuntimeError(f"{net}: cannot tell the <roundabout> elements apart")
    pieces = [text[a:b] for a, b in spans]
    pieces.insert(0, pieces.pop(chosen))
    gaps = "".join(text[b:a] for (_, b), (a, _) in itertools.pairwise(spans))  # kept, after
    with _open_net(net, "w") as handle:
        handle.write(text[: spans[0][0]] + "".join(pieces) + gaps + text[spans[-1][1] :])
    return found[chosen]


def _check_usable(osm: Path, net: Path, which: str) -> None:
    """An OsmImportError unless the net's first roundabout (``which``) is a usable one."""
    from predictor.roadmap import RoadMapError, load_sumo_net

    try:
        road = load_sumo_net(net)
    except RoadMapError as exc:
        reason = str(exc).removeprefix(f"{net}: ")
        raise OsmImportError(f"{osm}: the roundabout of {which} is not usable: {reason}") from None
    if not road.od_routes():
        raise OsmImportError(
            f"{osm}: the roundabout of {which} has no route from an entry to another arm's "
            f"exit ({len(road.arms)} arms: are its roads one-way the wrong way round?)"
        )
    if ring_turn(road) < 0:
        raise OsmImportError(
            f"{osm}: the roundabout of {which} circulates clockwise, but roundabout-gym "
            "simulates right-hand traffic (counter-clockwise rings): an extract from a "
            "left-hand-traffic country, or a ring way drawn against its oneway, cannot be used"
        )


def ring_turn(road: RoadMap) -> float:
    """The angle (rad) that the ring lanes of ``road`` sweep round its centre.

    Positive when the ring circulates counter-clockwise (right-hand traffic), negative when
    clockwise; about 2 pi in size when the ring lanes go all round (junctions cut out).
    """
    total = 0.0
    for lane in road.lanes.values():
        if lane.kind != "ring":
            continue
        rel = lane.shape - road.centre
        steps = np.diff(np.arctan2(rel[:, 1], rel[:, 0]))
        total += float(np.sum(np.arctan2(np.sin(steps), np.cos(steps))))
    return total


def _open_net(path: Path, mode: str) -> IO[str]:
    """Open a net file as text, through gzip where its name ends in ``.gz``."""
    if path.name.endswith(".gz"):
        return gzip.open(path, "wt" if mode == "w" else "rt", encoding="utf-8")
    return path.open(mode, encoding="utf-8")


__all__ = [
    "NETCONVERT_OPTIONS",
    "NetRoundabout",
    "OsmImportError",
    "net_from_osm",
    "net_roundabouts",
    "ring_turn",
    "typemap_file",
]
