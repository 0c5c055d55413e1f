# DDPG-EH as in the paper (Sec. 3.3 and Table 2): ddpg.yaml (see its comments: "paper" and "MATLAB default")
# with the error-history observation, the only change.
extends: ddpg.yaml
ddpg:
  env_id: EWIP-EH-v0                 # paper: 10 states + 6 (e_x, e_z) pairs = 22 observations
