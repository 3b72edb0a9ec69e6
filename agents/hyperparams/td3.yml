# TD3 hyperparameters of the PneumaGym envs, in rl-zoo3's format (see ppo.yml for the two
# commands that read this file). Starting values, to be tuned by experiment.
#
# Gaussian exploration noise of std noise_std on the [-1, 1] actions (rl-zoo3's
# noise_type / noise_std); 16 sub-envs x 1 step, 2 gradient steps (update-to-data 1/8: a
# 100k-step training near a minute on 2 cores; 8 envs with 4 gradient steps ran 20k steps
# in 5 min beside another job).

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
  learning_rate: !!float 1e-3
  noise_type: normal
  noise_std: 0.05
  policy_kwargs: "dict(net_arch=[256, 256])"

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
  learning_rate: !!float 1e-3
  noise_type: normal
  noise_std: 0.05
  policy_kwargs: "dict(net_arch=[256, 256])"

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
  learning_rate: !!float 1e-3
  noise_type: normal
  noise_std: 0.05
  policy_kwargs: "dict(net_arch=[256, 256])"
