# ppo_eh_tracking with a reward whose tracking terms do not saturate at the lags the first run plateaued at.
# Run with --init-from the ppo_eh_tracking run (the actor and observation statistics; the critic starts fresh).
# The observation, the disturbances and the PPO settings are ppo_eh_tracking's (see there for the changes from
# ppo_eh_analytic and why). Changed from ppo_eh_tracking, and why:
#   ppo_eh_tracking (9.6 M steps, 24 min) survived the paper trajectory in PyBullet but lagged 0.3-1 m behind:
#   with x_error_weight 0.75 and alive_bonus 0.3 the saturated cost is flat (tanh > 0.95) beyond ~0.5 m of
#   error, so a lagging robot gets no gradient toward the reference.
extends: ppo_eh_tracking.yaml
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
    x_error_weight: 0.3           # changed from 0.75, with alive_bonus 0.5: the cost of a 1 m lag is 0.3 of a
    velocity_error_weight: 0.25   # saturation level of 0.5 (tanh 0.6), so the reward still rises as the lag shrinks
    alive_bonus: 0.5              # changed from 0.3 (the level the cost saturates at); a fall (50) = 100 steps
  gamma: 0.995                   # changed from 0.99: a 2 s horizon (catching up a lag takes seconds)
