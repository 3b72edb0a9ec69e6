# PPO hyperparameters of the PneumaGym envs, in rl-zoo3's format: the same file trains with
#   python -m agents.train --env PneumaGym/GainScheduling-v0 --algo ppo
#   python -m rl_zoo3.train --algo ppo --env PneumaGym/GainScheduling-v0 \
#       --gym-packages pneuma_gym --conf-file agents/hyperparams/ppo.yml
# Starting values, to be tuned by experiment (override any key with --hyperparams key:value,
# env arguments with --env-kwargs key:value). Numbers in exponent notation need !!float
# (PyYAML reads a bare 1e-3 as a string, and rl-zoo3 passes it on as one).
#
# Actions are in [-1, 1] (gain multipliers max_scale ** a, valve commands, normalised gains):
# log_std_init -1 (std 0.37) keeps most exploration samples inside the box, where a std of
# 1 would clip about a third of them. Observations and rewards are normalised (VecNormalize,
# gamma = the algorithm's).

# Every 50 ms the agent scales the gains of the base controller (default: hand-tuned;
# base_gains may name a best_gains.json, relative to the current folder). Episodes of
# train-v0 last 5-8 s, 100-160 decisions; gamma 0.98 looks ~50 decisions (2.5 s) ahead.
PneumaGym/GainScheduling-v0:
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  n_envs: 16
  normalize: true
  env_kwargs:
    suite: train-v0
    preview_intervals: 4
    action_rate_penalty: 0.0
    # base_gains: runs/tuned/best_gains.json
  n_steps: 256            # 16 x 256 = 4096 steps (~30 episodes) per update
  batch_size: 512
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init=-1.0)"

# One decision per episode: the gains of a whole train-v0 case from the plant and scenario
# features (a contextual bandit). gamma does not matter (every episode is one step);
# small rollouts, since every step is a whole rollout of the closed loop.
PneumaGym/GainTuning-v0:
  n_timesteps: !!float 2e4
  policy: MlpPolicy
  n_envs: 16
  normalize: true
  env_kwargs:
    suite: train-v0
  n_steps: 8              # 16 x 8 = 128 episodes per update
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init=-1.0)"

# Residual valve commands (x residual_scale) over the base controller every 10 ms:
# 500-800 decisions per train-v0 episode; gamma 0.99 looks ~100 decisions (1 s) ahead.
PneumaGym/ValveControl-v0:
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  n_envs: 16
  normalize: true
  env_kwargs:
    suite: train-v0
    mode: residual
    base_controller: cooperative
    preview_intervals: 4
    action_rate_penalty: 0.0
    # base_gains: runs/tuned/best_gains.json
  n_steps: 512            # 16 x 512 = 8192 steps per update
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init=-1.0)"
