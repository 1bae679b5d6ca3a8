# The arm experiment's steps (the paper's ROS environment, conf/env/arm.yaml): 10 cm moves,
# 15 deg turns; pitch kept within +-80 deg (the arm's limit, vpp.envs.arm.ArmConfig).
defaults:
  - reference
  - _self_
move_step: 0.1
pitch_limit_deg: 80.0
