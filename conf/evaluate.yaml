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
checkpoint: null        # policy=learned: a vpp-train checkpoints/last.pt (its run's .hydra/ beside it)
epsilon: 0.0            # policy=learned: 0 greedy; the paper evaluated with 0.15; a list gives each
action_mask: null       # policy=learned: true acts only among actions that change the pose; null: as trained; a list gives each
plants: null            # a list, e.g. [2,4,6,8]: the generalisation study (one evaluation per count)
baselines:              # options of the learning-free policies
  greedy_gain:
    rays: 16            # rays across (x 3/4 down) of the lookahead view
    roi_weight: 4.0     # weight of unknown cells next to known ROI
  rvp:                  # the ROI-aware sampling planner (vpp.agents.RoiSamplingPlanner)
    roi_candidates: 24  # views sampled per plan at ROI frontiers ...
    frontier_candidates: 16  # ... at general frontiers (found solid cells next to unknown)
    random_candidates: 8     # ... anywhere in the workspace
    view_distance: [0.3, 0.9]   # metres from a view to its target
    elevation_deg: [-20.0, 50.0]
    cost_weight: 0.02   # utility lost per step of the walk (gains scaled to 1 per plan)
    rays: 16
    roi_weight: 4.0

hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/eval_multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
