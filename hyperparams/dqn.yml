# rl_zoo3 hyperparameters for DQN on the roundabout envs: the settings of `roundabout train
# --algo dqn` (agents/train.py). See hyperparams/ppo.yml for the command line
# (--gym-packages roundabout_env, --vec-env subproc: one SUMO per process) and for
# `--env-kwargs`, which replaces env_kwargs below instead of merging with them.

Roundabout-v0: &roundabout
  policy: MlpPolicy             # the observation is a flat Box by default, actions Discrete(4)
  n_timesteps: 100000           # `roundabout train --timesteps` default
  n_envs: 2                     # `roundabout train --n-envs` default
  env_kwargs:                   # TrainConfig.options for dqn
    obs_mode: predicted         # `roundabout train --obs-mode` default (the env's own is truth)
    action_type: discrete       # DQN needs discrete actions
    decision_features: true     # recorded by TrainConfig.options, so a model keeps its layout
  # Observations are divided by fixed scales (ScaledObservation), no running statistics:
  env_wrapper: agents.train.wrap_for_training
  normalize: false
  # hyperparameters("dqn", n_envs) in agents/train.py; the rest are SB3's DQN defaults
  buffer_size: 50000
  learning_starts: 1000
  exploration_fraction: 0.3
  policy_kwargs: "dict(net_arch=[64, 64])"
  # info["is_success"] in monitor.csv (roundabout train's Monitor logs no info keys)
  monitor_kwargs: "dict(info_keywords=('is_success',))"

# The other registered ids (ENV_IDS): the same settings.
RoundaboutDense-v0: *roundabout
RoundaboutTwoLane-v0: *roundabout
RoundaboutThreeArm-v0: *roundabout
RoundaboutRandom-v0: *roundabout
