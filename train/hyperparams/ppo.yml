# PPO hyperparameters keyed by env id (rl-baselines3-zoo style). `residual:` overrides the block
# for the residual agent (action = an extra acceleration on top of EO); `smoke:` is the tiny
# configuration the tests train with. Override anything with --hyperparams key=value.
# Training runs on the native batched env (vec_env: batched, train.vec_env.BatchedVecEnv) unless
# vec_env says dummy or subproc. The residual agent is best early and then drifts: the run keeps
# the checkpoint with the best evaluation median J. train/hyperparams/ablation.yml holds the
# variants the README's ablation tables compare (python -m train.ablation).
VisionGuidance/Rendezvous-v0:
  n_timesteps: 3000000    # plain agent: train.ablation's p64-feat-256, cut at 3M steps
  n_envs: 64
  policy: MlpPolicy
  n_steps: 256
  batch_size: 4096
  n_epochs: 5
  gamma: 1.0              # finite-horizon episodic cost: no discount
  gae_lambda: 0.99
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [256, 256], log_std_init: -1.5}
  features: true          # observation features (policies.features)
  normalize: true
  clip_reward: 100000.0   # VecNormalize's default (10) made PPO diverge on this cost scale
  shaping: true           # cost-to-go potential (training only, see train/wrappers.py)
  scenario: random
  residual_scale: 0.25
  eval_freq: 250000       # environment steps between evaluations
  eval_episodes: 100
  final_episodes: 100     # final evaluation on seeds 20000.. (disjoint from selection)
  residual:               # 64 batched envs, large minibatches (train.ablation: b64-4096x5)
    n_timesteps: 2000000
    n_envs: 64
    n_steps: 256
    batch_size: 4096
    n_epochs: 5
    learning_rate: 0.0003
    gamma: 0.999
    gae_lambda: 0.95
    shaping: false
    features: false
    policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0}
    eval_freq: 100000
    eval_episodes: 100
  smoke:
    n_timesteps: 1024
    n_envs: 2
    n_steps: 128
    batch_size: 128
    n_epochs: 2
    eval_freq: 512
    eval_episodes: 2
    final_episodes: 3

VisionGuidance/ObstacleAvoidance-v0:
  n_timesteps: 3000000    # plain agent: train.ablation's p64-feat-256, cut at 3M steps
  n_envs: 64
  policy: MlpPolicy
  n_steps: 256
  batch_size: 4096
  n_epochs: 5
  gamma: 1.0              # finite-horizon episodic cost: no discount
  gae_lambda: 0.99
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [256, 256], log_std_init: -1.5}
  features: true          # observation features (policies.features)
  normalize: true
  clip_reward: 100000.0   # VecNormalize's default (10) made PPO diverge on this cost scale
  shaping: true           # cost-to-go potential (training only, see train/wrappers.py)
  scenario: random
  residual_scale: 0.25
  eval_freq: 250000       # environment steps between evaluations
  eval_episodes: 100
  final_episodes: 100     # final evaluation on seeds 20000.. (disjoint from selection)
  residual:               # 64 batched envs, large minibatches (train.ablation: b64-4096x5)
    n_timesteps: 2000000
    n_envs: 64
    n_steps: 256
    batch_size: 4096
    n_epochs: 5
    learning_rate: 0.0003
    gamma: 0.999
    gae_lambda: 0.95
    shaping: false
    features: false
    policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0}
    eval_freq: 100000
    eval_episodes: 100
  smoke:
    n_timesteps: 1024
    n_envs: 2
    n_steps: 128
    batch_size: 128
    n_epochs: 2
    eval_freq: 512
    eval_episodes: 2
    final_episodes: 3

VisionGuidance/MovingTarget-v0:
  n_timesteps: 3000000    # plain agent: the rendezvous' setting (train.ablation's p64-feat-256)
  n_envs: 64
  policy: MlpPolicy
  n_steps: 256
  batch_size: 4096
  n_epochs: 5
  gamma: 1.0              # finite-horizon episodic cost: no discount
  gae_lambda: 0.99
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [256, 256], log_std_init: -1.5}
  features: true          # observation features (policies.features)
  normalize: true
  clip_reward: 100000.0   # VecNormalize's default (10) made PPO diverge on this cost scale
  shaping: true           # cost-to-go potential (training only, see train/wrappers.py)
  scenario: random
  residual_scale: 0.25
  eval_freq: 250000       # environment steps between evaluations
  eval_episodes: 100
  final_episodes: 100     # final evaluation on seeds 20000.. (disjoint from selection)
  residual:               # 64 batched envs, large minibatches (train.ablation: b64-4096x5)
    n_timesteps: 2000000
    n_envs: 64
    n_steps: 256
    batch_size: 4096
    n_epochs: 5
    learning_rate: 0.0003
    gamma: 0.999
    gae_lambda: 0.95
    shaping: false
    features: false
    policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0}
    eval_freq: 100000
    eval_episodes: 100
  smoke:
    n_timesteps: 1024
    n_envs: 2
    n_steps: 128
    batch_size: 128
    n_epochs: 2
    eval_freq: 512
    eval_episodes: 2
    final_episodes: 3
