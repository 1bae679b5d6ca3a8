# The robot-arm env (vpp.make_arm_env, PyBullet): a Franka Panda on a pole among four
# plants, two with 7 fruits each, an RGB-D camera at the tool. Its scene and camera are
# under `arm` (vpp.envs.arm.ArmConfig); the scene and sensor groups do not apply.
type: arm
num_envs: 1
max_steps: 300          # step budget (truncation); the time budget is arm.time_budget
pose_history: 5
pose_absolute: false    # as env=p3d
absolute_height: null   # as env=p3d: here the arm's workspace, 0.45-1.4 m (env=p3d_arm sets the same)
backtrack_mask: false   # as env=p3d (needs arm.action_mask)
arm:
  world_size: [2.4, 2.4, 1.4]
  resolution: 0.01
  pole_height: 0.4
  plant_offsets: [[0.6, 0.6], [-0.6, -0.6], [0.6, -0.6], [-0.6, 0.6]]
  fruit_plants: 2
  fruits_per_plant: 7
  plant_seed: 0
  image: [64, 48]
  v_fov_deg: 58.0
  max_range: 1.5
  move_step: 0.1        # the paper's 10 cm / 15 deg
  turn_step_deg: 15.0
  time_budget: 120.0    # simulated seconds per episode (the paper's 2 minutes)
  roi_detection: color  # or segmentation
  roi_erosion: 0
  sensing: raycast      # or render (getCameraImage)
  control: position     # joint control in the stepped physics, or teleport (joints set at once)
  action_mask: false    # write action_mask (exact: one IK solve and path check per action per step)
observation_map:
  azimuth_bins: 36
  polar_bins: 18
  segments: 5
  max_distance: 2.0
  dtype: float32
visit_map:
  block_cells: 16
  radius: 1
