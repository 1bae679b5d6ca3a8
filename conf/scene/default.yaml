# The paper's P3D world: 4 m x 4 m x 1.5 m at 1 cm, four pepper-like plants placed at
# random (flips and x/y swaps as the reference), 0.5 m apart, 0.3 m from the walls.
_target_: vpp.scene.SceneConfig
world_size: [4.0, 4.0, 1.5]
resolution: 0.01
num_plants: 4
min_spacing: 0.5
wall_margin: 0.3
random_flip: true
random_swap: true
random_yaw: false
plants: [default]
plant_variants: 8
