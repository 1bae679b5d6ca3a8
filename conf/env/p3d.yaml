# The paper's P3D environment: the keys of vpp.make_env (scene, sensor and reward are
# their own groups). Defaults follow the reference code.
defaults:
  - actions: reference
  - _self_

num_envs: 4
fixed_scene: false      # true: every episode in the one scene of scene_seed (the greenhouse case)
scene_seed: null        # the fixed scene's seed, or the first seed of the pool (default: the env's seed)
scene_pool: null        # draw scenes from this many seeds instead of a fresh one per episode
workspace_margin: 0.05  # metres the camera keeps from walls, floor and ceiling
max_steps: 300          # time limit per episode (truncation); the evaluation uses 400
pose_history: 5         # N, pose changes the network sees
pose_absolute: false    # true: each pose-history frame also holds the absolute pitch and height (not in the paper)
absolute_height: null   # [low, high] m the absolute height is scaled over; null: the workspace's floor and ceiling
backtrack_mask: false   # true: the action mask also forbids undoing the last move (greedy policies' two-step loops; not in the paper)
observation_map:
  azimuth_bins: 36      # |W|, full circle
  polar_bins: 18        # |H|, full half-circle from up to down
  segments: 5           # |D|
  max_distance: 2.0     # d_obs, metres
  dtype: float32        # uint8: the cell counts instead of their shares (a quarter of the replay memory; same network input)
visit_map:
  block_cells: 16       # coverage blocks of 16^3 cells
  radius: 1             # 3 x 3 x 3 blocks around the camera are marked each step
