# ppo_tuned_shaped.yaml plus exploring starts, for PPO WITHOUT error history.
# Why: this policy sees no time and no reference, so it must become a state feedback that
# drives to x = 2 m. Every run from x = 0 (ppo_tuned: 2.9e6 steps / 45 min with the env's
# reward; ppo_tuned_shaped and its variants: 0.4-1.2e6 steps each) first learned to balance
# near x = 0 and then stood still there: the states near 2 m that would teach it where to
# go were never visited. Here each training episode starts at rest at x ~ U[-0.5, 2.5] m
# (the reference is unchanged, so a start at 2 m is "ahead" during the hold), which puts
# those states in the data from the first update.
# The reward as ppo_tuned_shaped.yaml (its comments say why); the rest as ppo_tuned.yaml.
extends: ppo_tuned_shaped.yaml
ppo:
  start_x_range: [-0.5, 2.5]      # added: exploring starts, see above (evaluation still starts at x = 0)
