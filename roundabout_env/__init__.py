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
#: Decisions (0.5 s) before an episode is truncated: 60 s on the shipped roundabouts; 90 s on
#: generated ones, whose longest routes (a 40 m ring, round five of six arms: about 330 m)
#: are 1.4 times the paper scenario's longest.
MAX_EPISODE_STEPS: dict[str, int] = {"RoundaboutRandom-v0": 180}
for _id, _kwargs in ENV_IDS.items():
    if _id not in _gym.registry:
        _gym.register(id=_id, entry_point=_ENTRY, kwargs=dict(_kwargs),
                      max_episode_steps=MAX_EPISODE_STEPS.get(_id, 120))  # fmt: skip

__all__ = ["ENV_IDS", "Scenario", "get_scenario", "scenario_names"]
__version__ = "0.1.0"
