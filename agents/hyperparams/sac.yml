# SAC hyperparameters of the PneumaGym envs, in rl-zoo3's format (see ppo.yml for the two
# commands that read this file). Starting values, to be tuned by experiment.
#
# The native vector env steps all sub-envs in one compiled call, so several sub-envs cost
# little more than one; gradient_steps per train_freq step sets the update-to-data ratio
# (16 envs x 1 step, 2 gradient steps: 1/8, which keeps a 100k-step training near a minute
# on 2 cores). Observations and rewards normalised (VecNormalize; SB3 stores raw rewards
# in the replay buffer and normalises the samples).

PneumaGym/GainScheduling-v0:
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  n_envs: 16
  normalize: true
  env_kwargs:
    suite: train-v0
    preview_intervals: 4
    action_rate_penalty: 0.0
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 256
  train_freq: 1
  gradient_steps: 2
  gamma: 0.98
  tau: 0.02
  learning_rate: !!float 7.3e-4
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[256, 256], log_std_init=-1.0)"

# one step per episode (contextual bandit): gamma does not matter
PneumaGym/GainTuning-v0:
  n_timesteps: !!float 1e4
  policy: MlpPolicy
  n_envs: 16
  normalize: true
  env_kwargs:
    suite: train-v0
  buffer_size: 100000
  learning_starts: 500
  batch_size: 256
  train_freq: 1
  gradient_steps: 2
  gamma: 0.99
  tau: 0.02
  learning_rate: !!float 7.3e-4
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[256, 256], log_std_init=-1.0)"

PneumaGym/ValveControl-v0:
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_envs: 16
  normalize: true
  env_kwargs:
    suite: train-v0
    mode: residual
    base_controller: cooperative
    preview_intervals: 4
    action_rate_penalty: 0.0
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  train_freq: 1
  gradient_steps: 2
  gamma: 0.99
  tau: 0.02
  learning_rate: !!float 7.3e-4
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[256, 256], log_std_init=-1.0)"
