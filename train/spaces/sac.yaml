# The jitted SAC's search space for `ewip tune`: RL Zoo's sample_sac_params as the starting point,
# narrowed as the DDPG space (16 robots, 1-4 updates a step, batches 64-512, networks up to 400-300);
# SAC learns its entropy coefficient from the initial value searched here, and log_std_init -4..-1
# (std 0.02-0.37: RL Zoo's up to 1 slips the wheel at once); saturate_cost as for PPO.
sac:
  learning_rate: {log_uniform: [3.0e-5, 3.0e-3]}
  batch_size: {choice: [64, 128, 256, 512]}
  buffer_size: {choice: [100000, 1000000]}
  gamma: {choice: [0.95, 0.98, 0.99, 0.995]}
  tau: {choice: [0.001, 0.005, 0.01, 0.02]}
  gradient_steps: {choice: [1, 2, 4]}
  learning_starts: {choice: [1000, 5000, 20000]}
  ent_coef: {choice: [auto, auto_0.1, auto_0.01]}
  policy_kwargs.log_std_init: {uniform: [-4.0, -1.0]}
  policy_kwargs.net_arch:
    choice:
      small: [64, 64]
      medium: [128, 128]
      large: [256, 256]
      paper: [400, 300]
  env_kwargs.saturate_cost: {choice: [true, false]}
