env_id: VisionGuidance/ObstacleAvoidance-v0
algo: ppo
agent: residual-cc
seed: 0
hyperparams:
  n_timesteps: 2000000
  n_envs: 64
  policy: MlpPolicy
  n_steps: 256
  batch_size: 4096
  n_epochs: 5
  gamma: 0.999
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -2.0
  features: false
  normalize: true
  clip_reward: 100000.0
  shaping: false
  scenario: random
  residual_scale: 0.25
  eval_freq: 100000
  eval_episodes: 100
  final_episodes: 100
