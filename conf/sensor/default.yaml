# The paper's camera: 80 x 60 rays over 80 x 60 degrees, 3 m range (pinhole model).
camera:
  _target_: vpp.sensor.PinholeCamera
  h_fov_deg: 80.0
  v_fov_deg: 60.0
  width: 80
  height: 60
  max_range: 3.0
depth_noise_std: 0.0   # metres; Gaussian noise on each returned depth
belief_mode: ideal     # ideal (the paper's simulation) or probabilistic (OctoMap log-odds)
