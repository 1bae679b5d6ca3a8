# The arm experiment's layout in the P3D env: its 2.4 m x 2.4 m x 1.4 m world at 1 cm with
# four plants centred 0.6 m along both axes from the pole (conf/env/arm.yaml's
# plant_offsets), drawn and flipped at random every episode as in scene=default. The arm
# env's own four plants are fixed, two of them without fruit; here every plant may bear
# fruit.
defaults:
  - default
  - _self_
world_size: [2.4, 2.4, 1.4]
placement: fixed
positions: [[1.8, 1.8], [0.6, 0.6], [1.8, 0.6], [0.6, 1.8]]
wall_margin: 0.0
