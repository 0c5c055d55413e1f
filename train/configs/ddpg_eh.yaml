# DDPG-EH as in the paper (Sec. 3.3 and Table 2). Settings the paper states are marked
# "paper"; the rest it does not give, and take the MATLAB RL Toolbox defaults its
# Simulink setup would have used (marked "MATLAB default").
ddpg:
  env_id: EWIP-EH-v0                 # paper: 10 states + 6 (e_x, e_z) pairs = 22 observations
  env_kwargs:
    control_dt: 0.05              # paper: sample time 0.05 s for DDPG
  n_timesteps: 2000000            # paper: 8578 episodes x 200 steps ~ 1.9e6 steps
  learning_rate_actor: 1.0e-5     # paper
  learning_rate_critic: 1.0e-4    # paper
  buffer_size: 1000000            # paper: experience buffer 1e6
  gamma: 0.99                     # paper
  batch_size: 64                  # MATLAB default MiniBatchSize
  tau: 0.001                      # MATLAB default TargetSmoothFactor
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 1
  noise_type: ornstein-uhlenbeck  # MATLAB default DDPG exploration noise
  noise_std: 0.3                  # MATLAB default OU standard deviation 0.3
  policy_kwargs:
    net_arch: [400, 300]          # the paper does not give sizes: Lillicrap et al.'s DDPG
  eval_freq: 10000
  checkpoint_freq: 50000
