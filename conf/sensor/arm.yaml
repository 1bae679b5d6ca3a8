# The arm's RGB-D camera (conf/env/arm.yaml: 64 x 48 pixels, 58 deg vertical field of view,
# 1.5 m range) in the P3D env, and OctoMap's probabilistic belief, as the arm env inserts.
defaults:
  - default
  - _self_
camera:
  h_fov_deg: 72.93     # from the vertical 58 deg and the 4:3 image, as ArmConfig.camera
  v_fov_deg: 58.0
  width: 64
  height: 48
  max_range: 1.5
belief_mode: probabilistic
