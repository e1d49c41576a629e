"""The environment's one configuration: a frozen, validated dataclass.

``RoundaboutConfig.from_options(**options)`` is what ``gym.make(id, **options)`` calls: an
unknown key or a value of the wrong type raises :class:`ConfigError` naming the key, so a
misspelled option never passes silently. Nested reward weights are a dataclass of their
own; ``reward=`` takes a mapping of the weights to change and keeps the others.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from predictor.indicators import IndicatorModel
from roundabout_env.scenarios import DENSITIES, scenario_names
from roundabout_env.scenarios.generated import DistributionError, RoundaboutDistribution

#: The ``scenario`` that draws a new generated roundabout every episode.
RANDOM = "random"

ObsMode = Literal["truth", "measured", "predicted"]

#: The indicator sensing the options default to (their reasons: predictor/indicators.py).
_INDICATOR_DEFAULTS = IndicatorModel()
ActionType = Literal["discrete", "continuous"]


class ConfigError(ValueError):
    """An unknown option, or an option with a bad value."""


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the named reward terms (each term is reported in ``info["rewards"]``).

    Attributes:
        progress: Per metre driven along the route.
        success: Once, on reaching the end of the exit.
        collision: Once, on a collision (negative).
        time: Per second (negative).
        harsh_braking: Per second of deceleration beyond ``harsh_decel`` (negative).
        harsh_decel: Deceleration counted as harsh, m/s^2.
    """

    progress: float = 0.01
    success: float = 1.0
    collision: float = -5.0
    time: float = -0.02
    harsh_braking: float = -0.2
    harsh_decel: float = 4.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
            ):
                raise ConfigError(f"reward weight {f.name!r} must be a number, got {value!r}")


@dataclass(frozen=True)
class RoundaboutConfig:
    """Options of ``Roundabout-v0`` (units SI).

    The roundabout is one of three, exclusively: a shipped ``scenario`` (``paper`` when
    nothing is said), the user's own SUMO net (``net_file``, with an optional
    ``route_file``), or ``scenario="random"``, a generated roundabout per episode drawn
    from ``random_roundabout`` (:mod:`roundabout_env.scenarios.generated`).

    Attributes:
        scenario: Shipped scenario name, or ``"random"``; None with ``net_file``.
        net_file: The user's own SUMO ``.net.xml`` with a roundabout.
        route_file: SUMO routes for ``net_file`` (the same for every ``density``); without
            it, traffic is generated from the net's topology at ``density`` (Poisson
            flows from every entry to every other exit, the default vehicle mix).
        random_roundabout: The distribution of ``scenario="random"``:
            :class:`~roundabout_env.scenarios.generated.RoundaboutDistribution`, or a
            mapping of its fields to change.
        density: Traffic density (``light``, ``medium``, ``dense``).
        decision_period: Seconds between agent decisions (a multiple of ``step_length``).
        step_length: SUMO step, s.
        warmup: Seconds of traffic before the ego is inserted.
        sensor_range: Radius around the ego within which cars are observed, m.
        xy_std: Position measurement noise, m (``measured``, ``predicted``).
        heading_std: Heading measurement noise, rad.
        indicator_compliance: Share of the other drivers who signal their exit with the
            turn indicator (``measured``, ``predicted``; drawn once per driver and episode;
            ``truth`` sees SUMO's indicators as they are). Default 0.5: field studies of
            roundabout exits count 30-75% of drivers signalling, 0.5 is the pessimistic
            middle.
        indicator_miss: Probability that a lit indicator is not detected, per sensor frame
            (every SUMO step in ``predicted``, every decision in ``measured``). Default 0.2:
            a camera classifier that sees a blinking lamp in most frames of a 10 Hz stream.
        indicator_false: Probability that a dark indicator is detected as lit (right or
            left), per frame. Default 0.02: a brake light or a reflection is rarely taken
            for a blinker.
        neighbours: Number K of nearest cars in the observation.
        neighbour_intent: Add to each neighbour's row the probability that it leaves (or
            is past, or more than 60 m of route away) before the ego's entry; off by default
            so that the observation of models trained before it keeps its size.
        decision_features: Add the gap-acceptance features (on by default): the ego's
            time to its yield line and entry point under a go plan, and each neighbour's
            time to the ego's entry point and probability of passing it first
            (:mod:`roundabout_env.envs.decision`). ``False`` gives the layout of before
            (5 + 15 K), which models trained before it need.
        obs_mode: ``truth``, ``measured`` or ``predicted``.
        obs_format: ``box`` (one flat vector) or ``dict``.
        action_type: ``discrete`` (brake hard, brake, keep, accelerate) or ``continuous``.
        max_accel: Largest commanded acceleration, m/s^2.
        max_decel: Largest commanded deceleration, m/s^2 (positive).
        max_speed: Ego speed limit, m/s.
        ego_route: (entry arm, exit arm), or None for a random route per episode.
        ego_start: Distance of the ego's start before the ring, m.
        horizon: Forecast horizon in the observation, s.
        backend: Where SUMO runs: ``libsumo`` (default) in this process, or, when another
            environment of this process already holds libsumo, in a helper process of its
            own (as ``process``, at close to the same speed); ``process`` always in a
            helper process; ``traci`` over traci's socket (several times slower).
        reward: Reward weights.
    """

    scenario: str | None = None
    net_file: str | None = None
    route_file: str | None = None
    random_roundabout: RoundaboutDistribution = field(default_factory=RoundaboutDistribution)
    density: str = "medium"
    decision_period: float = 0.5
    step_length: float = 0.1
    warmup: float = 60.0
    sensor_range: float = 60.0
    xy_std: float = 0.5
    heading_std: float = 0.5
    indicator_compliance: float = _INDICATOR_DEFAULTS.compliance
    indicator_miss: float = _INDICATOR_DEFAULTS.miss_rate
    indicator_false: float = _INDICATOR_DEFAULTS.false_rate
    neighbours: int = 6
    neighbour_intent: bool = False
    decision_features: bool = True
    obs_mode: ObsMode = "truth"
    obs_format: Literal["box", "dict"] = "box"
    action_type: ActionType = "discrete"
    max_accel: float = 2.5
    max_decel: float = 6.0
    max_speed: float = 13.89
    ego_route: tuple[int, int] | None = None
    ego_start: float = 100.0
    horizon: float = 3.0
    backend: Literal["libsumo", "process", "traci"] = "libsumo"
    reward: RewardWeights = field(default_factory=RewardWeights)

    def __post_init__(self) -> None:
        self._check_roundabout()
        if self.density not in DENSITIES:
            raise ConfigError(
                f"option 'density': unknown {self.density!r}; known: {list(DENSITIES)}"
            )
        for name in ("decision_period", "step_length", "sensor_range", "max_accel", "max_decel",
                     "max_speed", "ego_start", "horizon"):  # fmt: skip
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value > 0)
            ):
                raise ConfigError(f"option {name!r} must be a positive number, got {value!r}")
        for name in ("warmup", "xy_std", "heading_std"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value >= 0)
            ):
                raise ConfigError(f"option {name!r} must be a number >= 0, got {value!r}")
        for name in ("indicator_compliance", "indicator_miss", "indicator_false"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not 0.0 <= value <= 1.0
            ):
                raise ConfigError(
                    f"option {name!r} must be a probability, a number in [0, 1], got {value!r}"
                )
        ratio = self.decision_period / self.step_length
        if abs(ratio - round(ratio)) > 1e-6:
            raise ConfigError("option 'decision_period' must be a multiple of 'step_length'")
        if (
            isinstance(self.neighbours, bool)
            or not isinstance(self.neighbours, int)
            or self.neighbours < 1
        ):
            raise ConfigError(f"option 'neighbours' must be an int >= 1, got {self.neighbours!r}")
        if not isinstance(self.decision_features, bool):
            raise ConfigError(
                f"option 'decision_features' must be true or false, got {self.decision_features!r}"
            )
        if not isinstance(self.neighbour_intent, bool):
            raise ConfigError(
                f"option 'neighbour_intent' must be true or false, got {self.neighbour_intent!r}"
            )
        choices = {
            "obs_mode": ("truth", "measured", "predicted"),
            "obs_format": ("box", "dict"),
            "action_type": ("discrete", "continuous"),
            "backend": ("libsumo", "process", "traci"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ConfigError(
                    f"option {name!r} must be one of {allowed}, got {getattr(self, name)!r}"
                )
        if self.ego_route is not None and (
            len(self.ego_route) != 2 or not all(isinstance(a, int) for a in self.ego_route)
        ):
            raise ConfigError(
                f"option 'ego_route' must be (entry arm, exit arm), got {self.ego_route!r}"
            )
        if self.horizon > 5.0:
            raise ConfigError(f"option 'horizon' must be at most 5 s, got {self.horizon!r}")

    def _check_roundabout(self) -> None:
        from pathlib import Path

        for name in ("net_file", "route_file"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, str):
                raise ConfigError(f"option {name!r} must be a file path, got {value!r}")
            if value is not None and not Path(value).is_file():
                raise ConfigError(f"option {name!r}: {value}: no such file")
        if self.net_file is not None:
            if self.scenario is not None:
                raise ConfigError(
                    f"options 'scenario' ({self.scenario!r}) and 'net_file' both name the "
                    "roundabout; give one of them"
                )
        else:
            if self.route_file is not None:
                raise ConfigError("option 'route_file' goes with 'net_file'")
            if self.scenario is None:
                object.__setattr__(self, "scenario", "paper")
            if self.scenario not in (*scenario_names(), RANDOM):
                raise ConfigError(
                    f"option 'scenario': unknown {self.scenario!r}; known: "
                    f"{[*scenario_names(), RANDOM]} (or give net_file=your.net.xml)"
                )
        if not isinstance(self.random_roundabout, RoundaboutDistribution):
            raise ConfigError(
                "option 'random_roundabout' must be a mapping of distribution fields or a "
                "RoundaboutDistribution"
            )
        if self.scenario != RANDOM and self.random_roundabout != RoundaboutDistribution():
            raise ConfigError(
                "option 'random_roundabout' goes with scenario='random' "
                "(RoundaboutRandom-v0); here the roundabout is fixed"
            )
        if self.scenario == RANDOM:
            if self.ego_route is not None:
                raise ConfigError(
                    "option 'ego_route' cannot be given with scenario='random': the arms "
                    "differ from one generated roundabout to the next"
                )
            shortest = self.random_roundabout.approach_length[0]
            if isinstance(self.ego_start, (int, float)) and self.ego_start > shortest:
                raise ConfigError(
                    f"option 'ego_start' {self.ego_start} m is longer than the shortest "
                    f"generated approach ({shortest} m, random_roundabout 'approach_length')"
                )

    @property
    def is_random(self) -> bool:
        """Whether each episode draws a new generated roundabout."""
        return self.scenario == RANDOM

    @property
    def indicator_model(self) -> IndicatorModel:
        """How the ego senses the other cars' indicators (the three ``indicator_*`` options)."""
        return IndicatorModel(
            compliance=self.indicator_compliance,
            miss_rate=self.indicator_miss,
            false_rate=self.indicator_false,
        )

    @property
    def substeps(self) -> int:
        """SUMO steps per decision."""
        return round(self.decision_period / self.step_length)

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> RoundaboutConfig:
        """A config from keyword options; unknown keys are an error naming them."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ConfigError(f"unknown option(s) {unknown}; known: {sorted(known)}")
        opts = dict(options)
        if "reward" in opts and isinstance(opts["reward"], Mapping):
            weights = {f.name for f in dataclasses.fields(RewardWeights)}
            bad = sorted(set(opts["reward"]) - weights)
            if bad:
                raise ConfigError(f"unknown reward weight(s) {bad}; known: {sorted(weights)}")
            opts["reward"] = dataclasses.replace(RewardWeights(), **opts["reward"])
        elif "reward" in opts and not isinstance(opts["reward"], RewardWeights):
            raise ConfigError("option 'reward' must be a mapping of weights or RewardWeights")
        for name in ("net_file", "route_file"):
            if isinstance(opts.get(name), os.PathLike):
                opts[name] = os.fspath(opts[name])
        if "random_roundabout" in opts and isinstance(opts["random_roundabout"], Mapping):
            try:
                opts["random_roundabout"] = RoundaboutDistribution.from_mapping(
                    opts["random_roundabout"]
                )
            except DistributionError as exc:
                raise ConfigError(f"option {exc}") from None
        if "ego_route" in opts and opts["ego_route"] is not None:
            try:
                opts["ego_route"] = tuple(opts["ego_route"])
            except TypeError:
                raise ConfigError(
                    f"option 'ego_route' must be (entry arm, exit arm), got {opts['ego_route']!r}"
                ) from None
        return cls(**opts)
