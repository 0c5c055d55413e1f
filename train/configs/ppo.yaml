# PPO as in the paper (Sec. 3.3 and Table 2). Settings the paper states are marked
# "paper"; the rest it does not give, and take the MATLAB RL Toolbox PPO defaults its
# Simulink setup would have used (marked "MATLAB default"). PPO is on-policy: the
# paper's 1e6 experience buffer has no counterpart (the rollout is n_steps).
ppo:
  env_id: EWIP-v0                 # paper: 10 state observations
  env_kwargs:
    control_dt: 0.01              # paper: sample time 0.01 s for PPO
  n_timesteps: 10000000           # paper: 10015 episodes x 1000 steps ~ 1e7 steps
  learning_rate: 1.0e-4           # paper: actor and critic 1e-4 (one Adam optimiser in SB3)
  gamma: 0.99                     # paper
  n_steps: 512                    # MATLAB default ExperienceHorizon
  batch_size: 128                 # MATLAB default MiniBatchSize
  n_epochs: 3                     # MATLAB default NumEpoch
  clip_range: 0.2                 # MATLAB default ClipFactor
  ent_coef: 0.01                  # MATLAB default EntropyLossWeight
  gae_lambda: 0.95                # MATLAB default GAEFactor
  eval_freq: 50000
  checkpoint_freq: 200000
