"""SUMO's side of an episode: start it, warm the traffic up, insert the ego."""

from __future__ import annotations

from roundabout_env.config import RoundaboutConfig
from roundabout_env.scenarios import Scenario
from roundabout_env.sumo_adapter import (
    SimulationAlreadyRunningError,
    SumoConfig,
    SumoSimulation,
    SumoStartError,
    VehicleStates,
)

#: The ego's SUMO vehicle id.
EGO = "ego"


def start_traffic(scenario: Scenario, cfg: RoundaboutConfig, seed: int) -> SumoSimulation:
    """A started SUMO of ``scenario`` seeded ``seed``, after ``cfg.warmup`` s of traffic.

    Raises:
        SumoStartError: SUMO rejected the net or routes, at the start or during the
            warm-up (a route of a user's route file that the net cannot drive, say).
    """
    routes = (scenario.routes(cfg.density),)
    sim = SumoSimulation(SumoConfig(scenario.net_file, routes, cfg.step_length, cfg.backend))
    try:
        sim.start(seed=seed)
    except SimulationAlreadyRunningError:
        # another environment holds this process's libsumo: run libsumo in a helper
        # process, which gives the same traffic (tests/test_sumo_adapter.py) at close to
        # the same speed (scripts/bench_env.py), where traci took 1 s a reset and 10x a step
        sim = SumoSimulation(SumoConfig(scenario.net_file, routes, cfg.step_length, "process"))
        sim.start(seed=seed)
    try:
        warmup = round(cfg.warmup / cfg.step_length)
        if warmup:  # step(), not step_raw(): it subscribes every departing car
            sim.advance(warmup)
    except Exception as exc:  # libsumo's and traci's errors have no common type
        sim.close()
        files = " and ".join(str(p) for p in (scenario.net_file, *routes))
        raise SumoStartError(
            f"SUMO stopped during the warm-up on {files}: {str(exc).strip()}"
        ) from exc
    return sim


class EgoStartBlockedError(SumoStartError):
    """The ego's start stayed occupied: :func:`insert_ego` gave up."""


def insert_ego(sim: SumoSimulation, edges: tuple[str, ...], start: float) -> VehicleStates:
    """Add the ego on ``edges``, ``start`` m along the first, at 8 m/s; the first states with it.

    Raises:
        EgoStartBlockedError: Its start stayed blocked for 100 steps (10 s at the default
            step): the approach is jammed up to the ego's start, which on a user's net
            usually means a junction its cars cannot get through, or arm speeds far above
            the ring's; in dense traffic, now and then, a queue that reached back to it.
    """
    sim.add_ego(edges, vehicle_id=EGO, depart_pos=start, depart_speed=8.0)
    states = sim.step()
    for _ in range(100):
        if EGO in states.ids:
            return states
        states = sim.step()
    waiting = [
        f"{vid} at {states.lane_position[i]:.0f} m" for i, vid in enumerate(states.ids)
        if states.lane[i].rsplit("_", 1)[0] == edges[0] and states.speed[i] < 0.1
    ]  # fmt: skip
    raise EgoStartBlockedError(
        f"SUMO could not insert the ego on edge {edges[0]!r} at {start:.0f} m within "
        f"{100 * sim.config.step_length:g} s: its start stayed blocked (stopped on that edge: "
        f"{', '.join(waiting) or 'none'}); check that the net's cars get through the "
        "junction ahead (roundabout record --net shows it), or try a lower density"
    )
