# rl-zoo3-style hyperparameters for TrackedVehicle-v0 (SB3 argument names).  How they were found: not tuned
# on this env yet.  They are the rl-zoo3 / SB3 defaults for continuous-control MuJoCo tasks (HalfCheetah,
# Walker2d: lr 3e-4, 256x256 MLPs, batch 256) with gamma 0.98 because the comfort reward has no long-horizon
# goal; the shipped SAC policy is the only run made with them.  A sweep belongs in rl-zoo3's optuna tooling.
SAC:
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.98
  tau: 0.01
  policy_kwargs: {net_arch: [256, 256]}
  n_envs: 1
TD3:
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  action_noise_sigma: 0.1
  policy_kwargs: {net_arch: [256, 256]}
  n_envs: 1
PPO:
  policy: MlpPolicy
  learning_rate: 3.0e-4
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: {pi: [128, 128], vf: [128, 128]}}
  # 16 envs x 256 steps: rl-zoo's 4096-transition rollout, collected by the batched TrackedVecEnv in one numba
  # call per step; measured 4400 env steps/s in PPO training against 1950 with 4 x 1024 (2 cores)
  n_envs: 16
