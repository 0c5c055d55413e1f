# The tracking ablation (issue "The paper at its own budgets, and RL trackers at the LQR's level", part 2):
# each lever one variant over 3 seeds, against today's tracking configuration (ppo_base, ddpg_base: the
# tracking protocol's configs on the jitted learner), evaluated in PyBullet on the held-out references:
#   ewip study train/studies/tracking_ablation.yaml --out runs/tracking_ablation --max-concurrent 1
#   ewip stats EPISODES.csv --evaluate runs/tracking_ablation --protocol ablation --held-out 12 ...
# Levers, one at a time (the rest as the base):
#   budget      ppo x1 / x4 / x16 of 12 M env steps
#   reward      kind: quadratic (the LQR's kind of cost: squares, unsaturated; a gradient at every distance)
#   observation integral_error (the x error's integral: integral action), a longer preview (to 3 s)
#   algorithm   DDPG, TD3, SAC at the DDPG tracking config's 0.5 M steps, and PPO (ppo_base)
#   combined    quadratic + integral (the brief's trial: 0.145 m RMS at 12 M steps)
#   smoothing   an action low-pass filter (env option action_filter: time constant 0.03 s, so alpha = 0.25 at
#               PPO's 0.01 s, 0.625 at DDPG's 0.05 s; the loaded policy applies it as the env did), on top
#               of the reward's action_rate_weight (0.2 PPO, 0.1 DDPG) that every variant has; on PPO, DDPG
#               and (added once SAC led the algorithm lever, its torque steps at 1.2x the LQR's) SAC;
#               and a rate weight on SAC (sac_rate: action_rate_weight 0.3, 3x the base's), since the
#               filter on SAC doubled its torque steps instead of halving them
name: tracking_ablation
description: tracking levers (budget, reward shape, integral, preview, algorithm, action filter), 3 seeds each
seeds: 3
variants:
  ppo_base:
    config: ../configs/ppo_eh_tracking_fast.yaml
  ppo_quadratic:
    config: ../configs/ppo_eh_tracking_fast.yaml
    overrides: {ppo: {env_kwargs: {reward: quadratic}}}
  ppo_integral:
    config: ../configs/ppo_eh_tracking_fast.yaml
    overrides: {ppo: {env_kwargs: {integral_error: true}}}
  ppo_preview_long:
    config: ../configs/ppo_eh_tracking_fast.yaml
    overrides: {ppo: {env_kwargs: {reference_preview: [10, 25, 50, 100, 150, 200, 300]}}}
  ppo_quadratic_integral:
    config: ../configs/ppo_eh_tracking_fast.yaml
    overrides: {ppo: {env_kwargs: {reward: quadratic, integral_error: true}}}
  ddpg_base:
    config: ../configs/ddpg_eh_tracking_fast.yaml
  td3:
    config: ../configs/td3_eh_tracking_fast.yaml
  sac:
    config: ../configs/sac_eh_tracking_fast.yaml
  ppo_filter:
    config: ../configs/ppo_eh_tracking_fast.yaml
    overrides: {ppo: {env_kwargs: {action_filter: 0.03}}}
  ddpg_filter:
    config: ../configs/ddpg_eh_tracking_fast.yaml
    overrides: {ddpg: {env_kwargs: {action_filter: 0.03}}}
  sac_filter:
    config: ../configs/sac_eh_tracking_fast.yaml
    overrides: {sac: {env_kwargs: {action_filter: 0.03}}}
  sac_rate:
    config: ../configs/sac_eh_tracking_fast.yaml
    overrides: {sac: {env_kwargs: {action_rate_weight: 0.3}}}
  ppo_budget4:
    config: ../configs/ppo_eh_tracking_fast.yaml
    overrides: {ppo: {n_timesteps: 48000000, eval_freq: 4000000, checkpoint_freq: 4000000}}
  ppo_budget16:
    config: ../configs/ppo_eh_tracking_fast.yaml
    overrides: {ppo: {n_timesteps: 192000000, eval_freq: 16000000, checkpoint_freq: 8000000}}
