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
        # another environment holds this process's libsumo: run over traci instead,
        # which gives the same traffic (tests/test_sumo_adapter.py), only slower
        sim = SumoSimulation(SumoConfig(scenario.net_file, routes, cfg.step_length, "traci"))
        sim.start(seed=seed)
    try:
        for _ in range(round(cfg.warmup / cfg.step_length)):
            sim.step()  # step(), not step_raw(): it subscribes every departing car
    except Exception as exc:  # libsumo's and traci's errors have no common type
        sim.close()
        files = " and ".join(str(p) for p in (scenario.net_file, *routes))
        raise SumoStartError(
            f"SUMO stopped during the warm-up on {files}: {str(exc).strip()}"
        ) from exc
    return sim


def insert_ego(sim: SumoSimulation, edges: tuple[str, ...], start: float) -> VehicleStates:
    """Add the ego on ``edges``, ``start`` m along the first, at 8 m/s; the first states with it.

    Raises:
        RuntimeError: Its start stayed blocked for 100 steps.
    """
    sim.add_ego(edges, vehicle_id=EGO, depart_pos=start, depart_speed=8.0)
    states = sim.step()
    for _ in range(100):
        if EGO in states.ids:
            return states
        states = sim.step()
    raise RuntimeError("SUMO could not insert the ego car (its start stayed blocked)")
