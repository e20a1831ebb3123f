# Training variants for `python -m train.ablation run --env ENV --agent AGENT --variants ...`:
# each is a set of hyperparameter overrides on top of ppo.yml's block for the env and agent.
dummy8:
  note: "the earlier residual default: 8 single envs in SB3's DummyVecEnv, 100k steps"
  overrides: {vec_env: dummy, n_envs: 8, n_steps: 256, batch_size: 256, n_epochs: 10,
              learning_rate: 0.0001, n_timesteps: 100000, eval_freq: 10000, eval_episodes: 20}
dummy8-plain:
  note: "the earlier plain default: 8 single envs in DummyVecEnv, 600k steps"
  overrides: {vec_env: dummy, n_envs: 8, n_steps: 1024, batch_size: 256, n_epochs: 10,
              learning_rate: 0.0001, n_timesteps: 600000, eval_freq: 25000, eval_episodes: 20,
              features: false, policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}}
b64-4096x5:
  note: "batched VecEnv x 64, rollouts of 256 steps, minibatch 4096, 5 epochs, lr 3e-4, 2M steps"
  overrides: {vec_env: batched, n_envs: 64, n_steps: 256, batch_size: 4096, n_epochs: 5,
              learning_rate: 0.0003, n_timesteps: 2000000, eval_freq: 100000, eval_episodes: 100}
b64-1024x10:
  note: "batched VecEnv x 64, rollouts of 256 steps, minibatch 1024, 10 epochs, lr 1e-4, 1M steps"
  overrides: {vec_env: batched, n_envs: 64, n_steps: 256, batch_size: 1024, n_epochs: 10,
              learning_rate: 0.0001, n_timesteps: 1000000, eval_freq: 100000, eval_episodes: 100}
p64:
  note: "plain agent, batched VecEnv x 64, rollouts of 256 steps, minibatch 4096, 5 epochs, lr 3e-4, 10M steps"
  overrides: {vec_env: batched, n_envs: 64, n_steps: 256, batch_size: 4096, n_epochs: 5,
              learning_rate: 0.0003, n_timesteps: 10000000, eval_freq: 250000, eval_episodes: 100,
              features: false, policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}}
p64-feat:
  note: "p64 with the observation features (policies.features)"
  overrides: {vec_env: batched, n_envs: 64, n_steps: 256, batch_size: 4096, n_epochs: 5,
              learning_rate: 0.0003, n_timesteps: 10000000, eval_freq: 250000, eval_episodes: 100,
              features: true, policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}}
p64-feat-256:
  note: "p64-feat with a [256, 256] network"
  overrides: {vec_env: batched, n_envs: 64, n_steps: 256, batch_size: 4096, n_epochs: 5,
              learning_rate: 0.0003, n_timesteps: 10000000, eval_freq: 250000, eval_episodes: 100,
              features: true, policy_kwargs: {net_arch: [256, 256], log_std_init: -1.5}}
p64-1024x10-feat:
  note: "plain agent, batched VecEnv x 64, minibatch 1024, 10 epochs, lr 1e-4, 5M steps, features"
  overrides: {vec_env: batched, n_envs: 64, n_steps: 256, batch_size: 1024, n_epochs: 10,
              learning_rate: 0.0001, n_timesteps: 5000000, eval_freq: 250000, eval_episodes: 100,
              features: true, policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}}
