# @package _global_
# experiment=fast in the arm experiment's setting (env=p3d_arm scene=arm sensor=arm): the
# arm's steps, envelope, clock, plant layout and camera in the P3D env, for a policy that
# the arm env (vpp-eval env=arm) then runs, or that vpp-train env=arm init_from=... goes on
# training in the arm itself.
defaults:
  - fast
  - override /env: p3d_arm
  - override /scene: arm
  - override /sensor: arm
  - _self_

env:
  max_steps: 1000       # fast's 300 would end episodes before the arm's 120-second budget
  # the absolute pitch and height in the pose history, as the shipped policy (docs: networks
  # and learning); scaled over the arm env's 0.45-1.4 m (env.absolute_height of env=p3d_arm),
  # so vpp-eval env=arm env.pose_absolute=true gives the network the same numbers
  pose_absolute: true
