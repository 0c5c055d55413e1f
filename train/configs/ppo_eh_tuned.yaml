# Tuned beside the paper's ppo_eh.yaml to learn within ~1 h on a shared 2-core CPU.
# Kept from the paper: PPO, control period 0.01 s, gamma 0.99, Adam. Changed, and why:
extends: ppo_eh.yaml
ppo:
  n_timesteps: 20000000
  n_envs: 8                       # changed from 1: more decorrelated data per update
  vec_env: dummy                  # in-process: on 2 shared cores worker processes only add IPC
  normalize: {norm_obs: true, norm_reward: true}  # changed: scale observations (mm errors vs ~20 rad
                                  # wheel angle) and returns (the -50 fall vs <= 0.3 per step)
  learning_rate: 3.0e-4           # changed from 1e-4: SB3's default, ~3x faster progress per update
  n_steps: 256                    # x 8 envs = 2048 steps per rollout
  batch_size: 256
  n_epochs: 10                    # changed from 3: more use of each (costly) rollout
  ent_coef: 0.0                   # changed from 0.01: entropy bonus keeps the noise PPO is criticised for
  use_sde: true                   # changed: state-dependent exploration held for 4 steps (40 ms):
  sde_sample_freq: 4              # white noise at 100 Hz is filtered out by the plant, and jitters
  policy_kwargs:
    log_std_init: -1.0
    net_arch: {pi: [64, 64], vf: [64, 64]}
  eval_freq: 20000
  stop_on_success: true           # the aim: the first policy that completes the trajectory
