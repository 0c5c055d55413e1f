# The jitted PPO's search space for `ewip tune`: RL Zoo's sample_ppo_params (rl_zoo3/hyperparams_opt.py)
# as the starting point, narrowed where this task or the jitted learner needs it:
#   - n_steps x 64 robots = 2,048-8,192 per rollout, each a multiple of every batch size;
#   - batch 256-2,048 and at most 20 epochs, so a 1e7-step run stays within ~10 min on one core;
#   - learning rate 1e-5..1e-3 (RL Zoo's upper 1 diverges); log_std_init -3..-1 (std 0.05-0.37: larger
#     exploration slips the wheel and ends an analytic episode, docs/training.md);
#   - saturate_cost: the paper's eq. 31 read saturated (tanh, the project's default) or not.
ppo:
  learning_rate: {log_uniform: [1.0e-5, 1.0e-3]}
  n_steps: {choice: [32, 64, 128]}
  batch_size: {choice: [256, 512, 1024, 2048]}
  n_epochs: {choice: [5, 10, 20]}
  gamma: {choice: [0.95, 0.98, 0.99, 0.995, 0.999]}
  gae_lambda: {choice: [0.8, 0.9, 0.95, 0.98, 1.0]}
  clip_range: {choice: [0.1, 0.2, 0.3]}
  ent_coef: {log_uniform: [1.0e-8, 1.0e-2]}
  vf_coef: {uniform: [0.2, 1.0]}
  max_grad_norm: {choice: [0.3, 0.5, 1.0, 2.0, 5.0]}
  policy_kwargs.log_std_init: {uniform: [-3.0, -1.0]}
  policy_kwargs.net_arch:
    choice:
      small: {pi: [64, 64], vf: [64, 64]}
      medium: {pi: [128, 128], vf: [128, 128]}
      large: {pi: [256, 256], vf: [256, 256]}
  policy_kwargs.activation_fn: {choice: [tanh, relu]}
  env_kwargs.saturate_cost: {choice: [true, false]}
