# Tuned beside the paper's ddpg_eh.yaml to learn within ~1 h on a shared 2-core CPU.
# Kept from the paper: DDPG itself (no TD3 target smoothing / twin critics / delay),
# control period 0.05 s, buffer 1e6, gamma 0.99, Adam, the actor:critic learning-rate
# ratio 1:10. Changed, and why:
extends: ddpg_eh.yaml
ddpg:
  n_timesteps: 1000000
  normalize: {norm_obs: true, norm_reward: false}  # changed: the raw observations span mm errors to
                                  # ~20 rad wheel angles; per-feature scaling makes the error history visible
  learning_rate_actor: 1.0e-4     # changed from 1e-5: at 1e-5 the actor barely moves in the ~1e5
  learning_rate_critic: 1.0e-3    # updates an hour allows; both x10, ratio kept
  batch_size: 128                 # changed from 64: steadier critic targets per update
  tau: 0.005                      # changed from 1e-3: faster-tracking target networks (SB3 default)
  learning_starts: 5000           # changed: ~100 random-ish episodes before updates start
  noise_type: normal              # changed from OU 0.3: at 0.3 the robot falls within ~0.4 s and
  noise_std: 0.1                  # never sees the move / stop phases of the trajectory
  policy_kwargs:
    net_arch: [128, 128]          # changed from 400-300: ~4x cheaper per update (measured 4 ms vs
                                  # >10 ms CPU per update at 256-256), ample for a balancing task
  eval_freq: 5000
  checkpoint_freq: 25000
  stop_on_success: true           # the aim: the first policy that completes the trajectory
