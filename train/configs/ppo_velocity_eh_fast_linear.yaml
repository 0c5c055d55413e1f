# ppo_velocity_eh_fast.yaml under the velocity reward's unsaturated reading (reward = alive - cost + penalty,
# VelocityReward(saturate_cost=False)): with the saturated cost the twin's PPO learned to run on at speed errors
# of 1-2 m/s, which cost hardly more than 0.3 m/s (docs/two_wheel.md); a linear cost keeps a gradient back.
# The planar paper-protocol tune's best PPO-EH trial also chose the unsaturated reading.
extends: ppo_velocity_eh_fast.yaml
ppo:
  env_kwargs:
    reward: {saturate_cost: false}
