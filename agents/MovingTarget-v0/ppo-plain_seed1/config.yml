env_id: VisionGuidance/MovingTarget-v0
algo: ppo
agent: plain
seed: 1
hyperparams:
  n_timesteps: 3000000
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
    net_arch:
    - 256
    - 256
    log_std_init: -1.5
  features: true
  normalize: true
  clip_reward: 100000.0
  shaping: true
  scenario: random
  residual_scale: 0.25
  eval_freq: 250000
  eval_episodes: 100
  final_episodes: 100
