# vpp-eval: policies on the same evaluation episodes (scenes and starts from the seed).
defaults:
  - env: p3d
  - scene: default
  - sensor: default
  - reward: paper
  - _self_

policy: random          # random, perimeter, greedy_gain, rvp, learned; or a list: [random, rvp]
episodes: 30            # one per environment, run in parallel
steps: 400
seed: 0
device: cpu
progress: true          # a progress bar over each policy's episodes (run side by side)
checkpoint: null        # policy=learned: a vpp-train checkpoints/last.pt (its run's .hydra/ beside it), or pretrained
epsilon: 0.0            # policy=learned: 0 greedy; the paper evaluated with 0.15; a list gives each
action_mask: null       # policy=learned: true acts only among actions that change the pose; null: as trained; a list gives each
plants: null            # a list, e.g. [2,4,6,8]: the generalisation study (one evaluation per count)
baselines:              # options of the learning-free policies
  greedy_gain:
    rays: 16            # rays across (x 3/4 down) of the lookahead view
    cost_weight: 0.0    # utility lost per metre moved (rvp's 0.2 would tip every choice to a turn)
  rvp:                  # the ROI viewpoint planner (vpp.agents.RoiSamplingPlanner), the original's numbers
    roi_candidates: 100       # ROI views per plan, around free cells at the seen edge of a fruit
    frontier_candidates: 100  # exploration views per plan, along the normal of free cells between unknown and occupied
    random_candidates: 0      # random views added to the exploration pool (the original has none)
    view_distance: [0.3, 0.5] # metres from a view to its target (the original's sensor range)
    roi_threshold: 0.2  # ROI views while the best one's utility is above this, exploration views otherwise
    cost_weight: 0.2    # utility lost per metre from the camera to the view
    rays: 8             # rays across (x 3/4 down) of the exploration gain
    roi_radius: 0.3     # metres over which an ROI's weight on unknown cells fades to 0

hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/eval_multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
