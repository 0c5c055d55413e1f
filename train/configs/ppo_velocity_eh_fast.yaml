# ppo_velocity_eh.yaml on the jitted learner: the two-wheeled robot's analytic model in JAX
# (ewip_bullet.envs.jax_ewip2_env, flat ground), evaluated in PyBullet on the command suite as the SB3 twin is.
# Changed from ppo_velocity_eh, and why:
#   - learner: jax, backend: analytic, 64 robots x 32 steps = 2048 env steps per rollout (the SB3 twin's one
#     env x 2048), so a rollout is one batched program;
#   - batch 256 (64 minibatches of 32 k steps would be 8 x slower per update at the same sample count: the
#     planar ppo_eh_tuned_fast's choice), 10 epochs as the twin;
#   - domain randomization as sac_velocity_eh_fast (robots' bobs and friction, sensor noise; no push);
#   - log_std_init -1.5 (std 0.22, 0.11 N*m), as the planar ppo_eh_tuned_fast: below the ~0.25 N*m from rest
#     that slips a wheel, which ends an analytic episode (the twin's -1.0 would end most within a few steps);
#   - 5 M env steps (the SB3 twin plateaued from 1.8 M), evaluated every 500 k.
extends: ppo_velocity_eh.yaml
ppo:
  learner: jax
  backend: analytic
  n_envs: 64
  n_steps: 32
  batch_size: 256
  n_timesteps: 5000000
  env_kwargs:
    control_dt: 0.01
    randomize: {bob_mass: [0.8, 1.2], ground_friction: [0.7, 1.3]}
    sensor_noise: true
  policy_kwargs: {log_std_init: -1.5}
  eval_freq: 500000
  checkpoint_freq: 500000
