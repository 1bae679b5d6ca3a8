# A real depth camera's map: OctoMap log-odds and 1 cm Gaussian depth noise. Use with the
# arm environment or to see how the ideal simulation's numbers hold up.
defaults:
  - default
  - _self_
depth_noise_std: 0.01
belief_mode: probabilistic
