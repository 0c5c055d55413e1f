# PPO on EWIP-Jump-v0 WARM-STARTED BY BEHAVIOUR CLONING of the scripted jump (LQR + crouch/push/tuck,
# ewip_bullet.controllers.jump.JumpController), then DAgger with that controller labelling in shadow, then
# PPO fine-tuning at a low learning rate and a low log std. Not model-free PPO from scratch: plain PPO
# (ppo_jump.yaml) learns to avoid the step (a stall at its face ends the episode). On randomized steps:
# h in 2-5 cm, the edge within +-0.2 m of x = 1 m. One in-process env (the other core is kept free).
ppo:
  env_id: EWIP-Jump-v0
  env_kwargs:
    control_dt: 0.01
  wrappers:
    - step_randomization: {height: [0.02, 0.05], edge: [-0.2, 0.2]}
  warm_start:
    expert: jump
    episodes: 16                  # expert episodes (behaviour cloning)
    dagger_iterations: 6          # DAgger rounds: the learner acts (the expert with prob. beta**i), the expert labels
    dagger_episodes: 8
    beta: 0.5
    epochs: 30
    batch_size: 256
    learning_rate: 1.0e-3
    jump_weight: 5.0              # loss weight of the push and tuck samples
    log_std: -2.5                 # PPO's exploration after the warm start (std 0.08 of the action range)
    value_epochs: 10              # the critic fitted to the learner's discounted returns
    freeze_normalization: true    # PPO fine-tunes on the statistics the cloned network was fitted on
  n_timesteps: 100000
  n_envs: 1
  vec_env: dummy
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 1.0e-5
  gamma: 0.99
  n_steps: 8192                   # 8 episodes per update: one episode's gradient is mostly noise
  batch_size: 512
  n_epochs: 5
  target_kl: 0.01
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  use_sde: false
  policy_kwargs:
    log_std_init: -2.5
    net_arch: {pi: [256, 256], vf: [256, 256]}
  eval_freq: 10000
  checkpoint_freq: 50000
  stop_on_success: false
