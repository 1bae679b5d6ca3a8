# The P3D env in the arm experiment's setting (train here, then evaluate or fine-tune in
# env=arm): the arm's steps (actions=arm), its envelope around the pole (reach: a move or
# turn the arm cannot hold is refused) and its clock (each executed action costs the arm's
# mean seconds, an episode ends at its 120-second budget). Use with scene=arm sensor=arm,
# the arm's plants around its pole and its camera (experiment=arm_p3d sets all three).
# The numbers come from benchmarks/arm_reach.py (docs: the robot arm).
defaults:
  - p3d
  - override actions: arm
  - _self_

num_envs: 4
max_steps: 1000         # a step limit above the clock's: the 120-second budget ends an episode
# the arm env's height range (its workspace; this env's stops 5 cm under the ceiling), so
# that a policy reading its absolute height sees the same numbers in both envs
absolute_height: [0.45, 1.4]
reach:                  # vpp.envs.reach.ArmReach, about the arm env's pole (conf/env/arm.yaml)
  pole: [1.2, 1.2]      # the pole's axis: the centre of the arm's 2.4 m world
  base_height: 0.4      # the pole's top, where the arm's base sits
  shoulder_height: 0.333
  min_distance: 0.35    # metres from the shoulder
  max_distance: 0.85
  clearance: 0.05       # above the base
  max_yaw_deg: 90.0     # yaw at most this far from outward (from the pole's axis to the camera)
clock:                  # vpp.envs.reach.MoveClock: the arm env's mean seconds per executed action
  move_s: 0.22          # a 10 cm move
  turn_s: 0.17          # a 15 deg turn
  budget: 120.0         # simulated seconds per episode (the paper's two minutes)
