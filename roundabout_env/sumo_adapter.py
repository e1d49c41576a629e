"""The SUMO adapter: the only module of the project that talks to libsumo or traci.

:class:`SumoSimulation` starts SUMO in :meth:`~SumoSimulation.start` (never at import or
in ``__init__``), steps it, reads every vehicle's state through subscriptions (one call
per step for all vehicles, not one call per vehicle per value), drives an optional ego
vehicle, and ends SUMO in :meth:`~SumoSimulation.close`.

Backends (``SumoConfig.backend``):

- ``"libsumo"`` (default): SUMO inside this process, fastest. libsumo holds one
  simulation per process; starting a second one while the first is running raises
  :class:`SimulationAlreadyRunningError` instead of corrupting the first.
- ``"process"``: libsumo in a helper process of this simulation's own
  (:class:`ProcessSimulation`), the caller talking to it over a socket pair, one round
  trip per SUMO step. Any number per process, at close to libsumo's speed
  (``scripts/bench_env.py`` measures it). The environment uses it when another
  simulation holds this process's libsumo. Helper processes are kept for the next
  simulation once closed, and end with the interpreter.
- ``"traci"``: SUMO in a child process over traci's socket protocol, one call per value;
  any number per process, and ``gui=True`` runs ``sumo-gui``. Much slower: traci's connect
  waits a second, and each call is a round trip.

A process forked while this one runs libsumo (gymnasium's ``AsyncVectorEnv`` and SB3's
``SubprocVecEnv`` fork on Linux) starts with libsumo free: the parent's simulation is a
copy the child never drives (libsumo's start replaces it; the parent's is unharmed, as
``tests/test_backends.py`` checks).

State conventions (docs/conventions.md): positions in metres in the net's frame, heading in
radians counter-clockwise from +x wrapped to (-pi, pi] (SUMO's angle, degrees
clockwise from north, is converted here and nowhere else), speed in m/s.

Position is the vehicle's geometric centre, not SUMO's front bumper: SUMO reports the
front bumper and computes its angle from the front and rear positions, so the centre
``front - length/2 * (cos h, sin h)`` is the point whose velocity points along that
heading, which is what the CTRV model assumes.

Turn indicators (``VehicleStates.indicator``) are SUMO's signals (``VAR_SIGNALS``, in the
same subscription) as the codes of :mod:`predictor.indicators`: ``1`` right when bit 0
(``VEH_SIGNAL_BLINKER_RIGHT``) alone is set, ``2`` left when bit 1
(``VEH_SIGNAL_BLINKER_LEFT``) alone is, else ``0`` none. SUMO lights one side at a time
(7 s before a turn, before and during a lane change, before a parking stop); hazard
lights, which it shows on a car stopped off the rightmost lane as bit 2
(``VEH_SIGNAL_BLINKER_EMERGENCY``), and both blinker bits at once (only TraCI's
``setSignals`` sets those) point nowhere, so they read as none.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import itertools
import math
import os
import socket
import subprocess
import sys
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from typing_extensions import override

from roundabout_env.sumo_home import sumo_binary, sumo_home

Backend = Literal["libsumo", "process", "traci"]

# SUMO variable ids (traci.constants); fixed by SUMO's protocol.
VAR_SPEED = 0x40
VAR_POSITION = 0x42
VAR_ANGLE = 0x43
VAR_LENGTH = 0x44
VAR_LANE_ID = 0x51
VAR_LANEPOSITION = 0x56
VAR_SIGNALS = 0x5B
VAR_DEPARTED_VEHICLES_IDS = 0x74
VAR_ARRIVED_VEHICLES_IDS = 0x7A
VEHICLE_VARS = (VAR_POSITION, VAR_ANGLE, VAR_SPEED, VAR_LANE_ID, VAR_LANEPOSITION, VAR_SIGNALS)

#: Indicator code (0 none, 1 right, 2 left) of SUMO's signal bits 0-2 (right blinker,
#: left blinker, emergency blinker): one side alone is that side, anything else none.
_INDICATOR_OF_SIGNALS = (0, 1, 2, 0, 0, 0, 0, 0)


def indicator_of_signals(signals: Sequence[int]) -> NDArray[np.int8]:
    """Indicator codes (0 none, 1 right, 2 left) of SUMO signal integers (module docstring)."""
    return np.array([_INDICATOR_OF_SIGNALS[int(s) & 7] for s in signals], dtype=np.int8)


class SimulationError(RuntimeError):
    """SUMO could not be started, or was used in the wrong state."""


class SimulationAlreadyRunningError(SimulationError):
    """A second libsumo simulation was started in a process that already runs one."""


class SumoStartError(SimulationError):
    """SUMO itself failed to start (it rejected the net or routes), or a backend is missing.

    Unlike the other :class:`SimulationError` cases (an object used in the wrong state,
    which is a bug of the caller), this is about the user's files or installation.
    """


class SumoConfigError(ValueError):
    """A :class:`SumoConfig` with a bad value; the message names the field and the value."""


class SumoFileNotFoundError(SumoConfigError, FileNotFoundError):
    """A net or route file of a :class:`SumoConfig` that does not exist (names the path)."""


@dataclass(frozen=True)
class SumoConfig:
    """How to run SUMO.

    Attributes:
        net_file: SUMO network (``.net.xml``).
        route_files: Route/flow files (``.rou.xml``); may be empty.
        step_length: Simulation step, s (0.1 s by default, as the paper's data).
        backend: ``"libsumo"``, ``"process"`` or ``"traci"`` (the module docstring
            compares them).
        gui: Run ``sumo-gui`` (traci backend only).
        collision_action: SUMO's ``--collision.action`` (``warn`` keeps colliding
            vehicles so the caller sees the crash; ``remove`` takes them out).
        time_to_teleport: SUMO's ``--time-to-teleport``, s; -1 never teleports a
            blocked vehicle (teleports would cut ground-truth tracks).
        lane_change_duration: SUMO's ``--lanechange.duration``, s. SUMO's default (0)
            moves a car to the next lane within one step, a lateral jump of a lane
            width that no real car makes; 3 s gives smooth lane changes.
        extra_args: Further SUMO command-line arguments.
    """

    net_file: Path
    route_files: tuple[Path, ...] = ()
    step_length: float = 0.1
    backend: Backend = "libsumo"
    gui: bool = False
    collision_action: str = "warn"
    time_to_teleport: float = -1.0
    lane_change_duration: float = 3.0
    extra_args: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not Path(self.net_file).is_file():
            raise SumoFileNotFoundError(f"{self.net_file}: SUMO net file not found")
        for rf in self.route_files:
            if not Path(rf).is_file():
                raise SumoFileNotFoundError(f"{rf}: SUMO route file not found")
        if not (isinstance(self.step_length, (int, float)) and 0 < self.step_length <= 1.0):
            raise SumoConfigError(f"step_length must be in (0, 1] s, got {self.step_length!r}")
        if self.backend not in ("libsumo", "process", "traci"):
            raise SumoConfigError(
                f"backend must be 'libsumo', 'process' or 'traci', got {self.backend!r}"
            )
        if self.gui and self.backend != "traci":
            raise SumoConfigError("gui=True needs backend='traci' (libsumo has no GUI)")
        if self.collision_action not in ("none", "warn", "teleport", "remove"):
            raise SumoConfigError(f"unknown collision_action {self.collision_action!r}")


@dataclass(frozen=True)
class VehicleStates:
    """All vehicles' states at one time.

    Attributes:
        time: Simulation time, s.
        ids: SUMO vehicle ids, (N,).
        xy: (N, 2) centre positions, m.
        heading: (N,) rad, CCW from +x, in (-pi, pi].
        speed: (N,) m/s.
        lane: (N,) SUMO lane id of the front bumper (junction lanes start with ':').
        length: (N,) vehicle lengths, m.
        lane_position: (N,) distance of the front bumper from the start of its lane, m.
        indicator: (N,) int8 turn indicator codes, 0 none, 1 right, 2 left
            (:data:`predictor.indicators.INDICATOR_NAMES`), from SUMO's signals (module
            docstring). Left out, all none (states built by hand).
    """

    time: float
    ids: tuple[str, ...]
    xy: NDArray[np.float64]
    heading: NDArray[np.float64]
    speed: NDArray[np.float64]
    lane: tuple[str, ...]
    length: NDArray[np.float64]
    lane_position: NDArray[np.float64]
    indicator: NDArray[np.int8] = field(default_factory=lambda: np.zeros(0, dtype=np.int8))

    def __post_init__(self) -> None:
        n, ind = len(self.ids), self.indicator
        if isinstance(ind, np.ndarray) and ind.dtype == np.int8 and ind.shape == (n,):
            return  # the adapter's own (the fast path: states are made every step)
        ind = np.asarray(ind, dtype=np.int8)
        if ind.shape == (0,) and n:
            ind = np.zeros(n, dtype=np.int8)
        if ind.shape != (n,):
            raise ValueError(f"indicator has shape {ind.shape}, expected ({n},)")
        object.__setattr__(self, "indicator", ind)

    def index(self, vehicle_id: str) -> int:
        """Row of ``vehicle_id``; KeyError if it is not in the simulation now."""
        try:
            return self.ids.index(vehicle_id)
        except ValueError:
            raise KeyError(
                f"vehicle {vehicle_id!r} is not in the simulation at t={self.time:.1f} s"
            ) from None


def sumo_angle_to_heading(angle_deg: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """SUMO angle (degrees, clockwise from north) -> heading (rad, CCW from +x, (-pi, pi])."""
    h = np.radians(90.0 - np.asarray(angle_deg, dtype=np.float64))
    wrapped = np.arctan2(np.sin(h), np.cos(h))
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def heading_to_sumo_angle(heading: float) -> float:
    """Heading (rad, CCW from +x) -> SUMO angle (degrees clockwise from north, [0, 360))."""
    return (90.0 - math.degrees(heading)) % 360.0


_LIBSUMO_OWNER: SumoSimulation | None = None
_TRACI_LABELS = itertools.count()
#: Running traci simulations, closed at interpreter exit (else SUMO prints "peer shutdown").
_TRACI_RUNNING: weakref.WeakSet[SumoSimulation] = weakref.WeakSet()


class SumoSimulation:
    """One SUMO run. Create, :meth:`start`, :meth:`step` ..., :meth:`close`.

    Args:
        config: What to simulate and how.

    Example::

        sim = SumoSimulation(SumoConfig(net, (routes,)))
        sim.start(seed=1)
        states = sim.step()
        sim.close()
    """

    def __new__(cls, config: SumoConfig) -> SumoSimulation:
        """A :class:`ProcessSimulation` for backend ``process``, else this class."""
        if cls is SumoSimulation and config.backend == "process":
            return super().__new__(ProcessSimulation)
        return super().__new__(cls)

    def __init__(self, config: SumoConfig) -> None:
        self.config = config
        self._pid = os.getpid()
        self._api: Any = None
        self._label: str | None = None
        self._lengths: dict[str, float] = {}
        self._ego: str | None = None
        self._closed = False

    # ------------------------------------------------------------------ life cycle
    @property
    def running(self) -> bool:
        """Whether SUMO is started and not yet closed."""
        return self._api is not None

    def command(self, seed: int) -> list[str]:
        """The SUMO command line for ``seed``."""
        cfg = self.config
        binary = sumo_binary("sumo-gui" if cfg.gui else "sumo")
        cmd = [
            binary,
            "--net-file",
            str(cfg.net_file),
            "--step-length",
            f"{cfg.step_length:g}",
            "--seed",
            str(int(seed)),
            "--no-step-log",
            "true",
            "--no-warnings",
            "true",
            "--duration-log.disable",
            "true",
            "--collision.action",
            cfg.collision_action,
            "--collision.check-junctions",
            "true",
            "--collision.mingap-factor",
            "0",
            "--time-to-teleport",
            f"{cfg.time_to_teleport:g}",
            "--default.action-step-length",
            f"{cfg.step_length:g}",
            "--lanechange.duration",
            f"{cfg.lane_change_duration:g}",
        ]
        if cfg.route_files:
            cmd += ["--route-files", ",".join(str(r) for r in cfg.route_files)]
        if cfg.gui:
            cmd += ["--start", "true", "--quit-on-end", "true"]
        cmd += list(cfg.extra_args)
        return cmd

    def _files(self) -> str:
        """The net and route files, for messages (a route file may be the one at fault)."""
        return " and ".join(str(p) for p in (self.config.net_file, *self.config.route_files))

    def start(self, seed: int | None = None, rng: np.random.Generator | None = None) -> None:
        """Start SUMO, seeded by ``seed`` or by a draw from the caller's ``rng``.

        Raises:
            SimulationAlreadyRunningError: libsumo already runs a simulation in this process.
            SumoStartError: SUMO failed to start (a bad net or routes, a missing backend).
            SimulationError: this object is already running (a bug of the caller).
        """
        global _LIBSUMO_OWNER
        seed = self._seed_for_start(seed, rng)
        sumo_home()  # make sure SUMO_HOME points at the wheel before libsumo/traci look
        cmd = self.command(seed)
        if self.config.backend == "libsumo":
            if _LIBSUMO_OWNER is not None and _LIBSUMO_OWNER is not self:
                raise SimulationAlreadyRunningError(
                    "libsumo runs one simulation per process and one is already running here; "
                    "close() it, run each environment in its own process (AsyncVectorEnv, "
                    "SubprocVecEnv), or use backend='traci'"
                )
            libsumo = _import_backend("libsumo")
            try:
                libsumo.start(cmd)
            except Exception as exc:
                raise SumoStartError(f"SUMO failed to start on {self._files()}: {exc}") from exc
            _LIBSUMO_OWNER = self
            self._api = libsumo
        else:
            traci = _import_backend("traci")
            label = f"roundabout-gym-{next(_TRACI_LABELS)}"
            try:
                # traci prints "Retrying in 1 seconds" while SUMO boots; keep stdout clean
                with contextlib.redirect_stdout(io.StringIO()):
                    traci.start(cmd, label=label)
            except Exception as exc:
                raise SumoStartError(f"SUMO failed to start on {self._files()}: {exc}") from exc
            self._label = label
            self._api = traci.getConnection(label)
            _TRACI_RUNNING.add(self)
        self._pid = os.getpid()
        self._lengths = {}
        self._ego = None
        self._api.simulation.subscribe([VAR_DEPARTED_VEHICLES_IDS, VAR_ARRIVED_VEHICLES_IDS])

    def _seed_for_start(self, seed: int | None, rng: np.random.Generator | None) -> int:
        """The seed :meth:`start` uses; raises if this simulation is already running."""
        if self.running:
            raise SimulationError("this simulation is already running; close() it first")
        if seed is None:
            if rng is None:
                raise ValueError("start() needs a seed or an rng")
            seed = int(rng.integers(0, 2**31 - 1))
        return int(seed)

    def close(self) -> None:
        """End SUMO. Safe to call more than once.

        In a process forked from the one that started it, this only forgets the
        simulation: it is the parent's to end.
        """
        global _LIBSUMO_OWNER
        if self._api is None:
            return
        try:
            if self._pid == os.getpid():
                self._api.close()
        finally:
            _TRACI_RUNNING.discard(self)
            if _LIBSUMO_OWNER is self:
                _LIBSUMO_OWNER = None
            self._api = None
            self._label = None

    def __enter__(self) -> SumoSimulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ stepping
    def _require(self) -> Any:
        if self._api is None:
            raise SimulationError("the simulation is not running: call start() first")
        return self._api

    @property
    def time(self) -> float:
        """Current simulation time, s."""
        return float(self._require().simulation.getTime())

    def step(self) -> VehicleStates:
        """Advance one step and return every vehicle's state after it."""
        api = self._require()
        api.simulationStep()
        sim = api.simulation.getSubscriptionResults()
        for vid in sim.get(VAR_DEPARTED_VEHICLES_IDS, ()):
            api.vehicle.subscribe(vid, VEHICLE_VARS)
            self._lengths[vid] = float(api.vehicle.getLength(vid))
        for vid in sim.get(VAR_ARRIVED_VEHICLES_IDS, ()):
            self._lengths.pop(vid, None)
        return self.states()

    def advance(self, steps: int) -> VehicleStates:
        """:meth:`step` ``steps`` times (at least once); the states after the last.

        A warm-up in one call, which :class:`ProcessSimulation` makes one round trip.
        """
        states = self.step()
        for _ in range(steps - 1):
            states = self.step()
        return states

    def states(self) -> VehicleStates:
        """Every vehicle's state now, from the subscriptions (no per-vehicle calls)."""
        api = self._require()
        results = api.vehicle.getAllSubscriptionResults()
        # a vehicle added but not yet inserted (its start still blocked) has no lane and
        # SUMO's invalid value (-2^30) for its position and speed: it is not on the road yet
        ids = tuple(sorted(v for v, r in results.items() if r.get(VAR_LANE_ID)))
        rows = [results[v] for v in ids]
        return self._make_states(
            float(api.simulation.getTime()),
            ids,
            [r[VAR_POSITION] for r in rows],
            [r[VAR_ANGLE] for r in rows],
            [r[VAR_SPEED] for r in rows],
            tuple(r[VAR_LANE_ID] for r in rows),
            [self._lengths.get(v, 0.0) for v in ids],
            [r[VAR_LANEPOSITION] for r in rows],
            [_INDICATOR_OF_SIGNALS[r[VAR_SIGNALS] & 7] for r in rows],
        )

    def states_by_polling(self) -> VehicleStates:
        """The same as :meth:`states`, but with one call per vehicle per value.

        Only for benchmarks (``scripts/bench_sumo.py``): this is what subscriptions save.
        """
        api = self._require()
        veh = api.vehicle
        ids = tuple(sorted(veh.getIDList()))
        return self._make_states(
            float(api.simulation.getTime()),
            ids,
            [veh.getPosition(v) for v in ids],
            [veh.getAngle(v) for v in ids],
            [veh.getSpeed(v) for v in ids],
            tuple(veh.getLaneID(v) for v in ids),
            [veh.getLength(v) for v in ids],
            [veh.getLanePosition(v) for v in ids],
            [_INDICATOR_OF_SIGNALS[veh.getSignals(v) & 7] for v in ids],
        )

    @staticmethod
    def _make_states(
        time: float,
        ids: tuple[str, ...],
        front: list[Any],
        angle: list[float],
        speed: list[float],
        lanes: tuple[str, ...],
        lengths: list[float],
        lane_positions: list[float],
        indicators: list[int],
    ) -> VehicleStates:
        n = len(ids)
        # one conversion for the per-vehicle numbers, and the centre computed in place:
        # the adapter's cost per step is mostly numpy's per-call overhead
        num = np.array([angle, speed, lengths, lane_positions, indicators], dtype=np.float64)
        num = num.reshape(5, n)
        heading = sumo_angle_to_heading(num[0])
        length = num[2]
        offset = np.empty((n, 2))
        np.cos(heading, out=offset[:, 0])
        np.sin(heading, out=offset[:, 1])
        offset *= (0.5 * length)[:, None]
        centre = np.array(front, dtype=np.float64).reshape(n, 2)
        centre -= offset
        return VehicleStates(
            time,
            ids,
            centre,
            heading,
            num[1],
            lanes,
            length,
            num[3],
            num[4].astype(np.int8),
        )

    def step_raw(self) -> None:
        """Advance one step and read nothing (benchmarks).

        Cars that depart during raw steps are not subscribed, so :meth:`states` will not
        see them: use :meth:`step` in anything but a benchmark of the bare simulation.
        """
        self._require().simulationStep()

    # ------------------------------------------------------------------ collisions
    def colliding_vehicles(self) -> set[str]:
        """Ids of the vehicles involved in a collision during the last step."""
        return set(self._require().simulation.getCollidingVehiclesIDList())

    # ------------------------------------------------------------------ ego vehicle
    def add_vehicle(
        self,
        vehicle_id: str,
        route: Sequence[str],
        *,
        type_id: str = "DEFAULT_VEHTYPE",
        depart_pos: float = 0.0,
        depart_speed: float = 0.0,
        depart_lane: int | str = "best",
        safety_checks: bool = True,
    ) -> str:
        """Insert a vehicle now, on the first edge of ``route``.

        Args:
            vehicle_id: Id of the new vehicle.
            route: Edge ids from origin to destination.
            type_id: SUMO vehicle type (one of the routes file's, or SUMO's default).
            depart_pos: Distance of the front bumper from the start of the first edge, m.
            depart_speed: Initial speed, m/s.
            depart_lane: Lane index on the first edge, or SUMO's ``"best"``.
            safety_checks: Keep SUMO's car-following, right-of-way and speed-limit
                checks. Off, the vehicle drives exactly the commanded speed
                (:meth:`set_speed`), so it can crash, and crashes are reported by
                :meth:`colliding_vehicles`.

        Returns:
            The vehicle id.
        """
        api = self._require()
        route_id = f"{vehicle_id}_route"
        try:
            api.route.add(route_id, list(route))
            api.vehicle.add(
                vehicle_id,
                route_id,
                typeID=type_id,
                depart="now",
                departLane=str(depart_lane),
                departPos=f"{depart_pos:g}",
                departSpeed=f"{depart_speed:g}",
            )
        except Exception as exc:  # libsumo/traci raise TraCIException
            raise SimulationError(
                f"cannot insert vehicle {vehicle_id!r} on {list(route)}: {exc}"
            ) from exc
        api.vehicle.subscribe(vehicle_id, VEHICLE_VARS)
        self._lengths[vehicle_id] = float(api.vehicle.getLength(vehicle_id))
        if not safety_checks:
            api.vehicle.setSpeedMode(vehicle_id, 0)  # every check off: the caller is in charge
            api.vehicle.setLaneChangeMode(vehicle_id, 0)
        return vehicle_id

    def add_ego(self, route: Sequence[str], *, vehicle_id: str = "ego", **kwargs: Any) -> str:
        """Insert the ego vehicle: :meth:`add_vehicle` with ``safety_checks=False`` by default.

        Only one ego per simulation; its speed is commanded with :meth:`set_ego_speed`.
        """
        if self._ego is not None:
            raise SimulationError(f"an ego vehicle ({self._ego!r}) is already in the simulation")
        kwargs.setdefault("safety_checks", False)
        self._ego = self.add_vehicle(vehicle_id, route, **kwargs)
        return self._ego

    def set_speed(self, vehicle_id: str, speed: float) -> None:
        """Command a vehicle's speed (m/s) from the next step on."""
        _check_speed(speed)
        self._require().vehicle.setSpeed(vehicle_id, float(speed))

    def set_ego_speed(self, speed: float) -> None:
        """Command the ego's speed (m/s) for the next step."""
        if self._ego is None:
            raise SimulationError("no ego vehicle: call add_ego() first")
        self.set_speed(self._ego, speed)

    def drive_ego(self, speeds: Sequence[float]) -> list[tuple[VehicleStates, set[str]]]:
        """Command the ego each speed of ``speeds`` in turn and step after each.

        Returns, for each step, the states after it and the vehicles that collided in it;
        it stops after a step in which the ego collided or left the road (arrived). The
        environment's decision period in one call, which :class:`ProcessSimulation` makes
        one round trip.
        """
        if self._ego is None:
            raise SimulationError("no ego vehicle: call add_ego() first")
        out: list[tuple[VehicleStates, set[str]]] = []
        for speed in speeds:
            self.set_ego_speed(speed)
            states = self.step()
            hit = self.colliding_vehicles()
            out.append((states, hit))
            if self._ego in hit or self._ego not in states.ids:
                break
        return out

    @property
    def ego_id(self) -> str | None:
        """Id of the ego vehicle, or None."""
        return self._ego

    def vehicle_route(self, vehicle_id: str) -> tuple[str, ...]:
        """Edge ids of a vehicle's route."""
        return tuple(self._require().vehicle.getRoute(vehicle_id))

    def vehicle_type(self, vehicle_id: str) -> str:
        """SUMO type id of a vehicle."""
        return str(self._require().vehicle.getTypeID(vehicle_id))

    def min_expected_vehicles(self) -> int:
        """Vehicles in the net plus those still waiting to be inserted."""
        return int(self._require().simulation.getMinExpectedNumber())


class ProcessSimulation(SumoSimulation):
    """A :class:`SumoSimulation` whose libsumo runs in a helper process (backend ``process``).

    ``SumoSimulation(SumoConfig(..., backend="process"))`` makes one; its methods are those
    of :class:`SumoSimulation`, with the same results (``tests/test_sumo_adapter.py``
    compares the traffic). Each call is one round trip over a socket pair to the helper,
    whose :meth:`step` sends back the states and the collisions together, and
    :meth:`set_speed` does not wait for an answer: a ``process`` step costs one libsumo
    step plus one round trip. The helper is kept for the next simulation after
    :meth:`close`, and ends with the interpreter.
    """

    def __init__(self, config: SumoConfig) -> None:
        super().__init__(config)
        self._worker: _Worker | None = None
        self._colliding: set[str] = set()

    @override
    @property
    def running(self) -> bool:
        return self._worker is not None and self._pid == os.getpid()

    def _here(self) -> _Worker:
        """The helper of this simulation, if it runs and was started by this process."""
        if self._worker is None or self._pid != os.getpid():
            raise SimulationError("the simulation is not running: call start() first")
        return self._worker

    def _call(self, op: str, *args: Any, **kwargs: Any) -> Any:
        return self._here().call(op, *args, **kwargs)

    @override
    def start(self, seed: int | None = None, rng: np.random.Generator | None = None) -> None:
        seed = self._seed_for_start(seed, rng)
        worker = _IDLE_WORKERS.pop() if _IDLE_WORKERS else _Worker()
        try:
            worker.call("start", replace(self.config, backend="libsumo"), seed)
        except BaseException:
            _release(worker)
            raise
        self._worker, self._pid = worker, os.getpid()
        self._lengths, self._ego, self._colliding = {}, None, set()

    @override
    def close(self) -> None:
        worker, self._worker = self._worker, None
        if worker is None or self._pid != os.getpid():
            return
        try:
            worker.call("close")
        finally:
            _release(worker)

    @override
    @property
    def time(self) -> float:
        return float(self._call("time"))

    @override
    def step(self) -> VehicleStates:
        states, self._colliding = self._call("step")
        return states  # type: ignore[no-any-return]

    @override
    def advance(self, steps: int) -> VehicleStates:
        return self._call("advance", int(steps))  # type: ignore[no-any-return]

    @override
    def states(self) -> VehicleStates:
        return self._call("states")  # type: ignore[no-any-return]

    @override
    def states_by_polling(self) -> VehicleStates:
        return self._call("states_by_polling")  # type: ignore[no-any-return]

    @override
    def step_raw(self) -> None:
        self._call("step_raw")

    @override
    def colliding_vehicles(self) -> set[str]:
        return set(self._colliding)

    @override
    def add_vehicle(self, vehicle_id: str, route: Sequence[str], **kwargs: Any) -> str:
        return self._call("add_vehicle", vehicle_id, list(route), **kwargs)  # type: ignore[no-any-return]

    @override
    def add_ego(self, route: Sequence[str], *, vehicle_id: str = "ego", **kwargs: Any) -> str:
        if self._ego is not None:
            raise SimulationError(f"an ego vehicle ({self._ego!r}) is already in the simulation")
        self._ego = self._call("add_ego", list(route), vehicle_id=vehicle_id, **kwargs)
        return vehicle_id

    @override
    def drive_ego(self, speeds: Sequence[float]) -> list[tuple[VehicleStates, set[str]]]:
        for speed in speeds:
            _check_speed(speed)
        out: list[tuple[VehicleStates, set[str]]] = self._call("drive_ego", list(speeds))
        if out:
            self._colliding = out[-1][1]
        return out

    @override
    def set_speed(self, vehicle_id: str, speed: float) -> None:
        _check_speed(speed)
        self._here().post("set_speed", vehicle_id, float(speed))

    @override
    def vehicle_route(self, vehicle_id: str) -> tuple[str, ...]:
        return self._call("vehicle_route", vehicle_id)  # type: ignore[no-any-return]

    @override
    def vehicle_type(self, vehicle_id: str) -> str:
        return self._call("vehicle_type", vehicle_id)  # type: ignore[no-any-return]

    @override
    def min_expected_vehicles(self) -> int:
        return self._call("min_expected_vehicles")  # type: ignore[no-any-return]


class _Worker:
    """One helper process (``python -m roundabout_env._sumo_worker``) and its socket."""

    def __init__(self) -> None:
        ours, theirs = socket.socketpair()
        env = dict(os.environ)
        # the helper imports this package from where this process found it
        root = str(Path(__file__).resolve().parent.parent)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "roundabout_env._sumo_worker", str(theirs.fileno())],
                pass_fds=(theirs.fileno(),),
                stdin=subprocess.DEVNULL,
                env=env,
            )
        except OSError as exc:
            ours.close()
            raise SumoStartError(f"cannot start SUMO's helper process: {exc}") from exc
        finally:
            theirs.close()
        self.conn = Connection(ours.detach())
        self.pid = os.getpid()
        _ALL_WORKERS.append(self)

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None and not self.conn.closed

    def _lost(self, exc: BaseException) -> SimulationError:
        code = self.proc.poll()
        return SimulationError(
            f"SUMO's helper process (pid {self.proc.pid}) ended unexpectedly "
            f"(exit code {code}): {exc or type(exc).__name__}"
        )

    def post(self, op: str, *args: Any, **kwargs: Any) -> None:
        """Send a call and do not wait (an error comes back with the next :meth:`call`)."""
        try:
            self.conn.send((op, args, kwargs, False))
        except OSError as exc:
            raise self._lost(exc) from exc

    def call(self, op: str, *args: Any, **kwargs: Any) -> Any:
        """Run ``op`` in the helper and return its result, raising its error."""
        try:
            self.conn.send((op, args, kwargs, True))
            status, value = self.conn.recv()
        except (EOFError, OSError) as exc:
            raise self._lost(exc) from exc
        if status == "err":
            raise value
        return value

    def quit(self) -> None:
        """End the helper (it closes its SUMO first)."""
        if self.pid != os.getpid():
            return
        with contextlib.suppress(OSError):
            self.conn.send(("quit", (), {}, False))
        with contextlib.suppress(OSError):
            self.conn.close()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


#: Helper processes free for the next ProcessSimulation, and every one this process made.
_IDLE_WORKERS: list[_Worker] = []
_ALL_WORKERS: list[_Worker] = []


def _release(worker: _Worker) -> None:
    """Give ``worker`` back to the pool, or end it if it is broken."""
    if worker.alive:
        _IDLE_WORKERS.append(worker)
    else:
        worker.quit()


@atexit.register
def _at_exit() -> None:
    """End every helper process and traci connection, so SUMO prints nothing at exit."""
    for sim in list(_TRACI_RUNNING):
        with contextlib.suppress(Exception):
            sim.close()
    for worker in _ALL_WORKERS:
        worker.quit()


def _after_fork_in_child() -> None:
    """A forked child starts with libsumo free, and with no helpers (they are the parent's)."""
    global _LIBSUMO_OWNER
    _LIBSUMO_OWNER = None
    _IDLE_WORKERS.clear()
    _ALL_WORKERS.clear()
    _TRACI_RUNNING.clear()


os.register_at_fork(after_in_child=_after_fork_in_child)


def _check_speed(speed: float) -> None:
    """Raise ValueError unless ``speed`` is a finite, non-negative m/s value."""
    if not math.isfinite(speed) or speed < 0:
        raise ValueError(f"speed must be finite and >= 0 m/s, got {speed!r}")


def _import_backend(name: str) -> Any:
    """Import the SUMO backend module ``name`` (``libsumo`` or ``traci``) on first use."""
    try:
        if name == "libsumo":
            import libsumo

            return libsumo
        import traci

        return traci
    except ImportError as exc:
        raise SumoStartError(
            f"the SUMO backend {name!r} is not installed: `pip install {name}` "
            "(both are dependencies of roundabout-gym)"
        ) from exc


__all__ = [
    "Backend",
    "ProcessSimulation",
    "SimulationAlreadyRunningError",
    "SimulationError",
    "SumoConfig",
    "SumoConfigError",
    "SumoFileNotFoundError",
    "SumoSimulation",
    "SumoStartError",
    "VehicleStates",
    "heading_to_sumo_angle",
    "indicator_of_signals",
    "sumo_angle_to_heading",
]
