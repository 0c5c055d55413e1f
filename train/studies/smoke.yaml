# Smoke study: one tiny PPO and one tiny DDPG-EH run (each well under a minute on 2 cores).
# It checks the study machinery end to end (tests/test_study.py), not learning.
name: smoke
description: two tiny runs (paper PPO and paper DDPG-EH, shrunk) to test `ewip study`
seeds: [0]
variants:
  ppo:
    config: ../configs/ppo.yaml
    overrides:
      ppo:
        env_kwargs: {control_dt: 0.05}   # 200-step evaluations instead of 1000
        n_timesteps: 256
        n_steps: 128
        batch_size: 64
        n_epochs: 1
        policy_kwargs: {net_arch: [32, 32]}
        eval_freq: 128
        checkpoint_freq: 128
  ddpg_eh:
    config: ../configs/ddpg_eh.yaml
    overrides:
      ddpg:
        n_timesteps: 300
        buffer_size: 10000
        learning_starts: 100
        batch_size: 32
        policy_kwargs: {net_arch: [32, 32]}
        eval_freq: 150
        checkpoint_freq: 150
