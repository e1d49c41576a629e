"""roundabout-gym: a SUMO roundabout environment with the prediction stack in the loop.

Importing this package imports neither libsumo nor traci: SUMO is started by
:class:`roundabout_env.sumo_adapter.SumoSimulation` when a simulation begins.
"""

import gymnasium as _gym

from roundabout_env.scenarios import Scenario, get_scenario, scenario_names

_ENTRY = "roundabout_env.envs.roundabout:RoundaboutEnv"
#: Registered ids and the options each fixes (``gym.make(id, **more_options)``).
ENV_IDS: dict[str, dict[str, str]] = {
    "Roundabout-v0": {},
    "RoundaboutDense-v0": {"density": "dense"},
    "RoundaboutTwoLane-v0": {"scenario": "two-lane"},
    "RoundaboutThreeArm-v0": {"scenario": "three-arm"},
    "RoundaboutRandom-v0": {"scenario": "random"},
}
for _id, _kwargs in ENV_IDS.items():
    if _id not in _gym.registry:
        _gym.register(id=_id, entry_point=_ENTRY, max_episode_steps=120, kwargs=dict(_kwargs))

__all__ = ["ENV_IDS", "Scenario", "get_scenario", "scenario_names"]
__version__ = "0.1.0"
