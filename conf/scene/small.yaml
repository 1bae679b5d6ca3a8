# A tiny, coarse world for tests and smoke runs (seconds, not minutes).
defaults:
  - default
  - _self_
world_size: [1.6, 1.6, 1.0]
resolution: 0.04
num_plants: 2
min_spacing: 0.1
wall_margin: 0.05
plant_variants: 2
