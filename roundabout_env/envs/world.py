"""The roundabout an episode runs on: its scenario, map, ego routes and perception.

One :class:`World` per roundabout. A fixed roundabout (a shipped scenario or the user's
``net_file``) is loaded once, when the environment is made, so a net that is not a
usable roundabout fails at ``gym.make`` with a :class:`~roundabout_env.config.ConfigError`
naming the option; ``scenario="random"`` loads one per drawn roundabout at ``reset()``.
"""

from __future__ import annotations

import gzip
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from predictor.roadmap import RoadMap, RoadMapError, load_sumo_net
from roundabout_env.config import ConfigError, RoundaboutConfig
from roundabout_env.envs.perception import PERCEPTIONS, Perception
from roundabout_env.scenarios import Scenario, get_scenario

#: Generated roundabouts kept loaded by one environment (``scenario="random"``).
RECENT_WORLDS = 8


@dataclass(frozen=True)
class World:
    """A loaded roundabout.

    Attributes:
        scenario: Its net and route files.
        road: Its map.
        routes: The ego's routes, (entry arm, exit arm) -> SUMO edges.
        perception: The observation mode's perception on this map.
    """

    scenario: Scenario
    road: RoadMap
    routes: dict[tuple[int, int], tuple[str, ...]]
    perception: Perception


def fixed_scenario(cfg: RoundaboutConfig) -> Scenario:
    """The shipped scenario or the user's net of ``cfg`` (not ``scenario="random"``)."""
    if cfg.net_file is None:
        assert cfg.scenario is not None
        return get_scenario(cfg.scenario)
    check_root(cfg.net_file, "net", "option 'net_file'", "a SUMO network")
    check_route_file(cfg.route_file)
    try:
        return Scenario.from_net(cfg.net_file, cfg.route_file)
    except RoadMapError as exc:
        raise ConfigError(f"option 'net_file': {exc}") from None
    except ValueError as exc:  # write_routes: a net whose arms give no route
        raise ConfigError(f"option 'net_file': {cfg.net_file}: {exc}") from None


def check_route_file(route_file: str | None, label: str = "option 'route_file'") -> None:
    """ConfigError unless ``route_file`` (if any) is SUMO routes XML (``<routes>``)."""
    if route_file is not None:
        check_root(route_file, "routes", label, "SUMO routes")


def check_root(path: str, tag: str, label: str, what: str) -> None:
    """ConfigError unless the XML file ``path`` (or ``.gz``) has the root element ``tag``.

    ``label`` says where the path came from (``option 'net_file'``, ``--routes``). Only
    the first element is read, so a big net costs nothing here.
    """
    try:
        opener = gzip.open if path.endswith(".gz") else open
        with opener(path, "rb") as handle:
            _, first = next(ET.iterparse(handle, events=("start",)))
    except (ET.ParseError, OSError, EOFError, StopIteration) as exc:
        raise ConfigError(f"{label}: {path}: not XML ({exc})") from None
    if first.tag != tag:
        raise ConfigError(
            f"{label}: {path}: not {what} (the root element is <{first.tag}>, not <{tag}>)"
        )


def load_world(cfg: RoundaboutConfig, scenario: Scenario) -> World:
    """Load ``scenario``'s map and ego routes; ConfigError if it is no usable roundabout."""
    option = "net_file" if cfg.net_file is not None else "scenario"
    try:
        road = load_sumo_net(Path(scenario.net_file))
    except RoadMapError as exc:
        raise ConfigError(f"option {option!r}: {exc}") from None
    routes = road.od_routes()
    if not routes:
        raise ConfigError(
            f"option {option!r}: {scenario.net_file}: no route leads from an approach over "
            f"the ring to an exit of another arm (arms: "
            f"{[(a.index, len(a.approach_edges), len(a.exit_edges)) for a in road.arms]} as "
            "(arm, approaches, exits))"
        )
    return World(scenario, road, routes, PERCEPTIONS[cfg.obs_mode](cfg, road))


__all__ = [
    "RECENT_WORLDS",
    "World",
    "check_root",
    "check_route_file",
    "fixed_scenario",
    "load_world",
]
