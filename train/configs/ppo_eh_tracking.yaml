# PPO-EH for the tracking protocol: any reference of the ReferenceFamily, with domain randomization,
# trained on the batched analytic backend, judged in PyBullet (ewip_bullet.statistics.evaluate_policy).
# Changed from ppo_eh_analytic, and why:
extends: ppo_eh_analytic.yaml
ppo:
  env_kwargs:
    control_dt: 0.01
    relative_observation: true    # new: x - x_ref in place of x, 0 in place of phi. The dynamics depend on
                                  # neither; with them a policy memorises one trajectory (earlier runs did)
    reference_preview: [10, 25, 50, 100]
                                  # new: x_ref(t + p*0.01 s) - x at 0.1, 0.25, 0.5 and 1 s ahead. A departure
                                  # from the paper's eq. 28 (the MPC has a preview too): a move that starts
                                  # with a velocity step is announced before it starts, so the policy can
                                  # lean into it instead of falling at each first move
  n_envs: 32
  wrappers:                       # new: the tracking protocol's task and its domain randomization
    - reference_sampler: {paper_probability: 0.2}   # the default family (holds 0.5-3 s, moves 0.3-3 m at
                                                    # 0.1-0.8 m/s, 1-3 segments); the paper trajectory 1 in 5
    - start_states: {theta: 0.04, theta_dot: 0.1, x: 0.02}   # twice the evaluation's start noise
    - robot_randomization: {bob_mass: [0.8, 1.2], ground_friction: [0.7, 1.3]}   # the robustness scenarios' range
    - push: {impulse: [0.01, 0.04], probability: 0.5}   # up to the robustness scenario's 0.04 N*s, mid-run
    - observation_noise: {}                             # the default sensor noise (NOISE_STD)
  n_timesteps: 30000000           # an upper bound: runs are cut by --max-minutes
  n_steps: 128
  batch_size: 512
  eval_freq: 1000000              # changed from 100000: a PyBullet evaluation costs ~2 s of the one core
  eval_episodes: 2                # changed from 1: from rest and from start noise
  checkpoint_freq: 1000000
  stop_on_success: false          # changed: the paper trajectory is one member of the task, not the goal
