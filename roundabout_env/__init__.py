"""roundabout-gym: a SUMO roundabout environment with the prediction stack in the loop.

Importing this package imports neither libsumo nor traci: SUMO is started by
:class:`roundabout_env.sumo_adapter.SumoSimulation` when a simulation begins.
"""

from roundabout_env.scenarios import Scenario, get_scenario, scenario_names

__all__ = ["Scenario", "get_scenario", "scenario_names"]
__version__ = "0.1.0"
