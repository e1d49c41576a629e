"""Generated roundabouts: a new geometry and traffic mix per episode, built once and cached.

``RoundaboutRandom-v0`` (``scenario="random"``) draws one roundabout per ``reset()`` from a
:class:`RoundaboutDistribution` with the episode's random generator, so ``reset(seed=s)``
always gives the same roundabout. Each drawn :class:`~roundabout_env.scenarios.build.
RoundaboutSpec` is built by :func:`~roundabout_env.scenarios.build.build_scenario`
(plain XML, netconvert, one routes file per density) into a cache folder named by a
hash of the spec, so a roundabout is built once per machine and reused by every later
episode, process and run that draws it (:func:`cached_scenario`).

The distribution (every range uniform; the defaults of :class:`RoundaboutDistribution`):

==================  ============================================================
ring radius         16-40 m (centre to the middle of the carriageway)
arms                3-6, as many as fit: adjacent arms are at least
                    ``min_arm_spacing`` (22 m) of ring arc apart, so a ring of
                    16 m takes at most 4 arms, and rings from 21.1 m take 6
arm angles          the gaps between arms are the minimum spacing plus a
                    Dirichlet(2, ..., 2) share of the rest of the circle; the
                    whole layout is turned by a uniform angle
ring lanes          two with probability 0.3 on rings of 24 m and more, else one;
                    arms have as many lanes as the ring
approach length     130-200 m per roundabout (each arm as long)
speeds              arms 11.1-16.7 m/s (40-60 km/h); ring: the speed of a
                    lateral acceleration of 1.8-2.6 m/s^2 on its radius
                    (v = sqrt(a r)), within 6-11.1 m/s
traffic mix         the default mix (cars, compacts, SUVs, vans) with a truck
                    share of 0-12% (the others scaled to fill the rest)
demand              the ``density`` option's total inflow of a four-arm ring
                    (its vehicles per hour per arm times 4), shared by the
                    arms, times 0.7-1.3
==================  ============================================================

Why these: the radii and arm counts cover the urban single- and two-lane roundabouts of
the German and US guidelines (inscribed diameters 26-90 m), and the 22 m spacing keeps
the junctions of neighbouring arms apart (netconvert joins junctions closer than their
turning radii, and an entry and the next exit closer than a car length cannot be
driven). The shipped scenarios lie inside the distribution.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from roundabout_env.scenarios.build import (
    DEFAULT_VTYPES,
    DENSITIES,
    RoundaboutSpec,
    VehicleType,
    build_net,
    write_routes,
)

#: Environment variable that moves the cache of generated roundabouts.
CACHE_ENV = "ROUNDABOUT_GYM_CACHE"
#: Changed whenever the files built from a drawn roundabout change (the cache key has it).
BUILD_VERSION = 2


class DistributionError(ValueError):
    """A :class:`RoundaboutDistribution` that cannot be drawn from."""


def cache_dir() -> Path:
    """Where generated roundabouts are kept: ``$ROUNDABOUT_GYM_CACHE`` or the user cache."""
    given = os.environ.get(CACHE_ENV)
    if given:
        return Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "roundabout-gym" / "roundabouts"


@dataclass(frozen=True)
class RoundaboutDistribution:
    """The distribution generated roundabouts are drawn from (see the module table).

    Ranges are (low, high), drawn uniformly; lengths m, speeds m/s, accelerations m/s^2.

    Attributes:
        radius: Ring radius.
        arms: Fewest and most arms (integers).
        min_arm_spacing: Least ring arc between adjacent arms' ring nodes.
        two_lane_probability: Chance of two ring lanes (and two-lane arms).
        two_lane_min_radius: Smallest ring with two lanes.
        approach_length: Length of the arms.
        arm_speed: Speed limit of the arms.
        ring_lateral_accel: Lateral acceleration that sets the ring's speed limit.
        ring_speed_bounds: The ring's speed limit is kept within these.
        truck_share: Share of trucks in the traffic mix.
        demand_scale: Factor on the density's vehicles per hour per arm.
    """

    radius: tuple[float, float] = (16.0, 40.0)
    arms: tuple[int, int] = (3, 6)
    min_arm_spacing: float = 22.0
    two_lane_probability: float = 0.3
    two_lane_min_radius: float = 24.0
    approach_length: tuple[float, float] = (130.0, 200.0)
    arm_speed: tuple[float, float] = (11.1, 16.7)
    ring_lateral_accel: tuple[float, float] = (1.8, 2.6)
    ring_speed_bounds: tuple[float, float] = (6.0, 11.1)
    truck_share: tuple[float, float] = (0.0, 0.12)
    demand_scale: tuple[float, float] = (0.7, 1.3)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            pair = isinstance(f.default, tuple)
            items: tuple[Any, ...] = value if isinstance(value, tuple) else (value,)
            if len(items) != (2 if pair else 1) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in items
            ):
                want = "(low, high) numbers" if pair else "a number"
                raise DistributionError(f"random_roundabout {f.name!r}: want {want}, got {value!r}")
            if pair and items[0] > items[1]:
                raise DistributionError(
                    f"random_roundabout {f.name!r}: low {items[0]} above high {items[1]}"
                )
        lo, hi = self.arms
        if not (isinstance(lo, int) and isinstance(hi, int) and 2 <= lo <= hi <= 8):
            raise DistributionError(
                f"random_roundabout 'arms': want whole numbers 2 <= low <= high <= 8, "
                f"got {self.arms!r}"
            )
        if self.radius[0] < 10.0:
            raise DistributionError(
                f"random_roundabout 'radius': rings under 10 m cannot be driven, got {self.radius}"
            )
        if self.min_arm_spacing < 15.0:
            raise DistributionError(
                "random_roundabout 'min_arm_spacing': arms closer than 15 m of ring arc have "
                f"overlapping junctions, got {self.min_arm_spacing}"
            )
        if 2.0 * math.pi * self.radius[0] < lo * self.min_arm_spacing:
            raise DistributionError(
                f"random_roundabout: {lo} arms {self.min_arm_spacing} m apart do not fit on "
                f"a ring of {self.radius[0]} m; raise 'radius' or lower 'arms'"
            )
        if not 0.0 <= self.two_lane_probability <= 1.0:
            raise DistributionError("random_roundabout 'two_lane_probability' must be in [0, 1]")
        if not (0.0 <= self.truck_share[0] and self.truck_share[1] < 1.0):
            raise DistributionError("random_roundabout 'truck_share' must lie in [0, 1)")
        if self.approach_length[0] < 60.0:
            raise DistributionError("random_roundabout 'approach_length' must be at least 60 m")
        positive = ("arm_speed", "ring_lateral_accel", "ring_speed_bounds", "demand_scale")
        for name in positive:
            if getattr(self, name)[0] <= 0:
                raise DistributionError(f"random_roundabout {name!r} must be positive")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> RoundaboutDistribution:
        """The defaults with ``values`` changed; unknown names are an error naming them.

        A range may be given as a list, and as one number to fix it (``radius=30``).
        """
        known = {f.name for f in dataclasses.fields(cls)}
        bad = sorted(set(values) - known)
        if bad:
            raise DistributionError(
                f"unknown random_roundabout field(s) {bad}; known: {sorted(known)}"
            )
        ranges = {f.name for f in dataclasses.fields(cls) if isinstance(f.default, tuple)}
        fixed: dict[str, Any] = {}
        for k, v in values.items():
            if isinstance(v, list):
                v = tuple(v)
            elif k in ranges and isinstance(v, (int, float)) and not isinstance(v, bool):
                v = (v, v)
            fixed[k] = v
        return cls(**fixed)

    def draw(self, rng: np.random.Generator) -> GeneratedRoundabout:
        """One roundabout; the same ``rng`` state gives the same one."""
        radius = float(rng.uniform(*self.radius))
        fit = int(2.0 * math.pi * radius // self.min_arm_spacing)
        n = int(rng.integers(self.arms[0], min(self.arms[1], fit) + 1))
        spare = 2.0 * math.pi - n * self.min_arm_spacing / radius
        gaps = self.min_arm_spacing / radius + spare * rng.dirichlet(np.full(n, 2.0))
        turn = float(rng.uniform(0.0, 2.0 * math.pi))
        angles = (turn + np.concatenate([[0.0], np.cumsum(gaps[:-1])])) % (2.0 * math.pi)
        two_lane = bool(rng.random() < self.two_lane_probability)
        lanes = 2 if two_lane and radius >= self.two_lane_min_radius else 1
        accel = float(rng.uniform(*self.ring_lateral_accel))
        ring_speed = float(np.clip(math.sqrt(accel * radius), *self.ring_speed_bounds))
        return GeneratedRoundabout(
            radius=round(radius, 2),
            arm_angles=tuple(round(math.degrees(float(a)), 1) for a in np.sort(angles)),
            ring_lanes=lanes,
            approach_length=round(float(rng.uniform(*self.approach_length)), 1),
            arm_speed=round(float(rng.uniform(*self.arm_speed)), 2),
            ring_speed=round(ring_speed, 2),
            truck_share=round(float(rng.uniform(*self.truck_share)), 3),
            demand_scale=round(float(rng.uniform(*self.demand_scale)), 3),
        )


@dataclass(frozen=True)
class GeneratedRoundabout:
    """One drawn roundabout (values rounded as they are written to the net files).

    Attributes:
        radius: Ring radius, m.
        arm_angles: Direction of each arm from the centre, degrees CCW from +x.
        ring_lanes: Lanes on the ring and on each arm.
        approach_length: Length of each arm, m.
        arm_speed: Speed limit on the arms, m/s.
        ring_speed: Speed limit on the ring, m/s.
        truck_share: Share of trucks in the traffic.
        demand_scale: Factor on the density's demand.
    """

    radius: float
    arm_angles: tuple[float, ...]
    ring_lanes: int
    approach_length: float
    arm_speed: float
    ring_speed: float
    truck_share: float
    demand_scale: float

    @property
    def key(self) -> str:
        """A name unique to the geometry and traffic: a hash of every field.

        :data:`BUILD_VERSION` is hashed too, so a change to how they are built is not
        served stale from the cache.
        """
        text = json.dumps({**dataclasses.asdict(self), "build": BUILD_VERSION}, sort_keys=True)
        return "gen-" + hashlib.sha256(text.encode()).hexdigest()[:16]

    def demand(self, vehicles_per_hour_per_arm: float) -> float:
        """Vehicles per hour entering from each arm at a density of the shipped scenarios.

        The densities are per arm of a four-arm roundabout; here the same total enters
        however many arms there are (times ``demand_scale``). At the per-arm rate of a
        four-arm ring, the five- and six-arm single-lane rings saturated: of 100 seeds of
        scripted-predictive, 4 ran out of time queueing 30 m before the yield line.
        """
        return vehicles_per_hour_per_arm * 4.0 / len(self.arm_angles) * self.demand_scale

    def vtypes(self) -> tuple[VehicleType, ...]:
        """The default mix with this roundabout's truck share."""
        others = [vt for vt in DEFAULT_VTYPES if vt.vclass != "truck"]
        trucks = [vt for vt in DEFAULT_VTYPES if vt.vclass == "truck"]
        rest = sum(vt.probability for vt in others)
        out = [
            dataclasses.replace(vt, probability=vt.probability / rest * (1 - self.truck_share))
            for vt in others
        ]
        if self.truck_share > 0:
            out += [dataclasses.replace(vt, probability=self.truck_share) for vt in trucks]
        return tuple(out)

    def _numbered_angles(self) -> list[float]:
        """The arm angles in [-180, 180), in the order of the arm numbers (CCW from west)."""
        return sorted(round((a + 180.0) % 360.0 - 180.0, 1) for a in self.arm_angles)

    def spec(self) -> RoundaboutSpec:
        """The :class:`RoundaboutSpec` that builds it."""
        two = self.ring_lanes > 1
        return RoundaboutSpec(
            self.key,
            f"generated: radius {self.radius:g} m, {len(self.arm_angles)} arms at "
            f"{', '.join(f'{a:g}' for a in self._numbered_angles())} deg (arms 0, 1, ...), "
            f"{self.ring_lanes}-lane ring",
            radius=self.radius,
            arm_angles=self.arm_angles,
            ring_lanes=self.ring_lanes,
            arm_lanes=self.ring_lanes,
            approach_length=self.approach_length,
            ring_speed=self.ring_speed,
            arm_speed=self.arm_speed,
            junction_radius=5.0 if two else 4.0,
            vtypes=self.vtypes(),
        )


def build_once(final: Path, build: Callable[[Path], None]) -> Path:
    """The folder ``final``, filled by ``build(folder)`` unless an earlier call did.

    ``build`` writes into a temporary folder beside ``final`` that is then renamed into
    place, so concurrent processes never see half-written files (the loser of the race
    discards its copy), and a build that fails or is killed leaves nothing behind.
    """
    if (final / "done").is_file():
        return final
    if final.exists():  # left half-built by a process that was killed mid-rename
        shutil.rmtree(final, ignore_errors=True)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}-", dir=final.parent))
    try:
        build(tmp)
        (tmp / "done").write_text("")
        try:
            tmp.rename(final)
        except OSError:  # another process put it there first
            if not (final / "done").is_file():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return final


def cached_scenario(drawn: GeneratedRoundabout, root: Path | None = None) -> Path:
    """The folder holding ``drawn``'s net and routes (one file per density), built on first use."""

    def build(folder: Path) -> None:
        spec = drawn.spec()
        net = build_net(spec, folder)
        for density, vph in DENSITIES.items():
            write_routes(
                net,
                folder / f"{spec.name}.{density}.rou.xml",
                drawn.demand(vph),
                spec.vtypes,
            )
        (folder / "spec.json").write_text(json.dumps(dataclasses.asdict(drawn), indent=1) + "\n")

    return build_once((cache_dir() if root is None else root) / drawn.key, build)


__all__ = [
    "CACHE_ENV",
    "DistributionError",
    "GeneratedRoundabout",
    "RoundaboutDistribution",
    "build_once",
    "cache_dir",
    "cached_scenario",
]
