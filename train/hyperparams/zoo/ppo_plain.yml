# PPO hyperparameters of the plain agents in rl-baselines3-zoo's format, written by
# `python -m train.zoo hyperparams` from train/hyperparams/ppo.yml (do not edit: edit
# ppo.yml and rerun it; a test checks this file). Train with
#   python -m rl_zoo3.train --algo ppo --env VisionGuidance/Rendezvous-v0 \
#     --gym-packages vision_guidance_env -conf train/hyperparams/zoo/ppo_plain.yml \
#     --eval-freq -1 --num-threads 1
VisionGuidance/Rendezvous-v0:
  n_timesteps: 3000000.0
  n_envs: 64
  policy: MlpPolicy
  n_steps: 256
  batch_size: 4096
  n_epochs: 5
  gamma: 1.0
  gae_lambda: 0.99
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [256, 256]
    log_std_init: -1.5
  normalize: {norm_obs: true, norm_reward: true, clip_reward: 100000.0}
  env_kwargs: {scenario: random}
  env_wrapper: [train.wrappers.CostToGoShaping, policies.features.ObservationFeatures]
  callback:
  - train.zoo.MedianCostCallback: {eval_freq: 250000, episodes: 100}
VisionGuidance/ObstacleAvoidance-v0:
  n_timesteps: 3000000.0
  n_envs: 64
  policy: MlpPolicy
  n_steps: 256
  batch_size: 4096
  n_epochs: 5
  gamma: 1.0
  gae_lambda: 0.99
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [256, 256]
    log_std_init: -1.5
  normalize: {norm_obs: true, norm_reward: true, clip_reward: 100000.0}
  env_kwargs: {scenario: random}
  env_wrapper: [train.wrappers.CostToGoShaping, policies.features.ObservationFeatures]
  callback:
  - train.zoo.MedianCostCallback: {eval_freq: 250000, episodes: 100}
VisionGuidance/MovingTarget-v0:
  n_timesteps: 3000000.0
  n_envs: 64
  policy: MlpPolicy
  n_steps: 256
  batch_size: 4096
  n_epochs: 5
  gamma: 1.0
  gae_lambda: 0.99
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [256, 256]
    log_std_init: -1.5
  normalize: {norm_obs: true, norm_reward: true, clip_reward: 100000.0}
  env_kwargs: {scenario: random}
  env_wrapper: [train.wrappers.CostToGoShaping, policies.features.ObservationFeatures]
  callback:
  - train.zoo.MedianCostCallback: {eval_freq: 250000, episodes: 100}
