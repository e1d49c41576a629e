"""The shipped roundabout scenarios, and scenarios made from a user's own SUMO net.

Each shipped scenario is a folder beside this file holding the plain SUMO XML it was
built from, the ``.net.xml`` built by netconvert, and one routes file per traffic
density (see :mod:`roundabout_env.scenarios.build`, which rebuilds them all).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from roundabout_env.scenarios.build import DENSITIES, SCENARIO_DIR, SPECS, write_routes
from roundabout_env.scenarios.generated import (
    GeneratedRoundabout,
    build_once,
    cache_dir,
    cached_scenario,
)


class UnknownScenarioError(ValueError):
    """A scenario name or traffic density that does not exist."""


@dataclass(frozen=True)
class Scenario:
    """A roundabout network and its traffic.

    Attributes:
        name: Scenario name (``paper``, ``two-lane``, ...) or the net file's stem.
        description: One line for listings.
        net_file: SUMO network file.
        route_files: Routes file by density name (``light``, ``medium``, ``dense``).
    """

    name: str
    description: str
    net_file: Path
    route_files: dict[str, Path]

    def routes(self, density: str = "medium") -> Path:
        """The routes file of ``density``; UnknownScenarioError if there is none."""
        try:
            return self.route_files[density]
        except KeyError:
            raise UnknownScenarioError(
                f"unknown traffic density {density!r} for scenario {self.name!r}; "
                f"known: {', '.join(self.route_files)}"
            ) from None

    @classmethod
    def from_net(cls, net_file: str | Path, route_file: str | Path | None = None) -> Scenario:
        """A scenario from any SUMO net with a roundabout.

        Without ``route_file``, routes for every density are generated from the net's
        topology (every entry to every other exit) once per net: they are kept in the
        cache of :func:`~roundabout_env.scenarios.generated.cache_dir`, in a folder named
        by a hash of the net file's bytes, so a changed net gets new routes.
        """
        net = Path(net_file)
        if not net.is_file():
            raise FileNotFoundError(f"SUMO net file not found: {net}")
        if route_file is not None:
            rf = Path(route_file)
            if not rf.is_file():
                raise FileNotFoundError(f"SUMO route file not found: {rf}")
            routes = {density: rf for density in DENSITIES}
        else:
            stem = net_name(net)
            digest = hashlib.sha256(net.read_bytes()).hexdigest()[:16]

            def build(folder: Path) -> None:
                for density, vph in DENSITIES.items():
                    write_routes(net, folder / f"{stem}.{density}.rou.xml", vph)

            out = build_once(cache_dir() / f"routes-{stem}-{digest}", build)
            routes = {density: out / f"{stem}.{density}.rou.xml" for density in DENSITIES}
        return cls(net_name(net), f"user net {net}", net, routes)

    @classmethod
    def generated(cls, drawn: GeneratedRoundabout) -> Scenario:
        """The scenario of a generated roundabout, built into the cache on first use."""
        folder = cached_scenario(drawn)
        spec = drawn.spec()
        return cls(
            name=spec.name,
            description=spec.description,
            net_file=folder / f"{spec.name}.net.xml",
            route_files={d: folder / f"{spec.name}.{d}.rou.xml" for d in DENSITIES},
        )


def net_name(net: Path) -> str:
    """A net file's name without ``.net.xml`` (or ``.net.xml.gz``, ``.xml``)."""
    name = net.name
    for suffix in (".gz", ".xml", ".net"):
        name = name.removesuffix(suffix)
    return name


def scenario_names() -> list[str]:
    """Names of the shipped scenarios."""
    return list(SPECS)


def get_scenario(name: str) -> Scenario:
    """The shipped scenario ``name``; UnknownScenarioError (listing the known ones) if none."""
    if name not in SPECS:
        raise UnknownScenarioError(f"unknown scenario {name!r}; known: {', '.join(SPECS)}")
    folder = SCENARIO_DIR / name
    return Scenario(
        name=name,
        description=SPECS[name].description,
        net_file=folder / f"{name}.net.xml",
        route_files={d: folder / f"{name}.{d}.rou.xml" for d in DENSITIES},
    )


__all__ = ["DENSITIES", "Scenario", "UnknownScenarioError", "get_scenario", "scenario_names"]
