!!python/object/apply:collections.OrderedDict
- - - batch_size
    - 4096
  - - callback
    - - train.zoo.MedianCostCallback:
          episodes: 100
          eval_freq: 100000
  - - clip_range
    - 0.2
  - - ent_coef
    - 0.0
  - - env_kwargs
    - scenario: random
  - - env_wrapper
    - - policies.residual.ResidualEOWrapper:
          law: eo
          scale: 0.25
  - - gae_lambda
    - 0.95
  - - gamma
    - 0.999
  - - learning_rate
    - 0.0003
  - - n_envs
    - 64
  - - n_epochs
    - 5
  - - n_steps
    - 256
  - - n_timesteps
    - 2000000.0
  - - normalize
    - clip_reward: 100000.0
      gamma: 0.999
      norm_obs: true
      norm_reward: true
  - - policy
    - MlpPolicy
  - - policy_kwargs
    - log_std_init: -2.0
      net_arch:
      - 64
      - 64
