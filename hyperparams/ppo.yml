# rl_zoo3 hyperparameters for PPO on the roundabout envs: the settings of `roundabout train
# --algo ppo` (agents/train.py), so both train the same model on the same env.
#
#   python -m rl_zoo3.train --algo ppo --env Roundabout-v0 --gym-packages roundabout_env \
#       --conf-file hyperparams/ppo.yml --vec-env subproc --num-threads 1 --seed 0 -f out/zoo
#   python -m rl_zoo3.enjoy --algo ppo --env Roundabout-v0 --gym-packages roundabout_env \
#       -f out/zoo --no-render -n 200
#
# --gym-packages roundabout_env imports the package, which registers the ids (ENV_IDS in
# roundabout_env/__init__.py). --vec-env subproc gives each env its own process, and so its
# own SUMO, as `roundabout train` does; rl_zoo3's default (dummy) steps every env in the
# main process, one after the other. --num-threads 1 leaves the cores to those processes.
# `roundabout train`'s evaluation and checkpoints (every 10000 steps, 10 episodes) are
# rl_zoo3's `--eval-freq 10000 --eval-episodes 10 --save-freq 10000`.
#
# env_kwargs are gym.make options. `--env-kwargs` on the command line REPLACES this dict
# (rl_zoo3 does not merge them): give obs_mode there too, e.g.
# `--env-kwargs "obs_mode:'truth'" warmup:5.0` (values are Python literals).

Roundabout-v0: &roundabout
  policy: MlpPolicy             # the observation is a flat Box by default, actions Discrete(4)
  n_timesteps: 100000           # `roundabout train --timesteps` default
  n_envs: 2                     # `roundabout train --n-envs` default
  env_kwargs:                   # TrainConfig.options for ppo
    obs_mode: predicted         # `roundabout train --obs-mode` default (the env's own is truth)
    action_type: discrete       # PPO is given discrete actions
    decision_features: true     # recorded by TrainConfig.options, so a model keeps its layout
  # Observations are divided by fixed scales (ScaledObservation), no running statistics:
  env_wrapper: agents.train.wrap_for_training
  normalize: false
  # hyperparameters("ppo", n_envs) in agents/train.py; the rest are SB3's PPO defaults
  n_steps: 256                  # steps per env per update (episodes last 30-120 decisions)
  batch_size: 64
  ent_coef: 0.01                # without it the policy collapsed onto "keep speed"
  gamma: 0.99
  policy_kwargs: "dict(net_arch=[64, 64])"
  # info["is_success"] in monitor.csv (roundabout train's Monitor logs no info keys)
  monitor_kwargs: "dict(info_keywords=('is_success',))"

# The other registered ids (ENV_IDS): the same settings.
RoundaboutDense-v0: *roundabout
RoundaboutTwoLane-v0: *roundabout
RoundaboutThreeArm-v0: *roundabout
RoundaboutRandom-v0: *roundabout
