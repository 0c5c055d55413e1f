# The jitted DDPG's search space for `ewip tune`: RL Zoo's sample_ddpg_params as the starting point,
# narrowed for this task and one CPU core: 16 robots per env step, 1-4 updates after each, batches of
# 64-512 and networks up to the paper's 400-300, so a 2e6-step run stays within ~30 min; separate actor
# and critic rates (the paper's own are 1e-5 / 1e-4); saturate_cost as for PPO.
ddpg:
  learning_rate_actor: {log_uniform: [1.0e-5, 1.0e-3]}
  learning_rate_critic: {log_uniform: [1.0e-4, 3.0e-3]}
  batch_size: {choice: [64, 128, 256, 512]}
  buffer_size: {choice: [100000, 1000000]}
  gamma: {choice: [0.95, 0.98, 0.99, 0.995]}
  tau: {choice: [0.001, 0.005, 0.01, 0.02]}
  gradient_steps: {choice: [1, 2, 4]}
  noise_type: {choice: [normal, ornstein-uhlenbeck]}
  noise_std: {uniform: [0.05, 0.5]}
  policy_kwargs.net_arch:
    choice:
      small: [64, 64]
      medium: [128, 128]
      large: [256, 256]
      paper: [400, 300]
  env_kwargs.saturate_cost: {choice: [true, false]}
