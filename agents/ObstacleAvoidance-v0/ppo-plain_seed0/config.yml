env_id: VisionGuidance/ObstacleAvoidance-v0
algo: ppo
agent: plain
seed: 0
hyperparams:
  n_timesteps: 600000
  n_envs: 8
  policy: MlpPolicy
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 1.0
  gae_lambda: 0.99
  learning_rate: 0.0001
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -1.5
  normalize: true
  clip_reward: 100000.0
  shaping: true
  scenario: random
  residual_scale: 0.25
  eval_freq: 25000
  eval_episodes: 20
