# A tiny tune for the tests and a first look: PPO-EH, 3 trials of 40k steps, judged from 2 starts.
name: smoke
trials: 3
judge: {starts: 2}
variants:
  ppo_eh:
    config: ../configs/ppo_eh_tuned_fast.yaml
    space: ../spaces/ppo.yaml
    overrides:
      ppo: {n_timesteps: 40000, n_envs: 64, eval_freq: 8192, checkpoint_freq: 20000}
