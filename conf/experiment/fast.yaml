# @package _global_
# The paper's training episodes (fresh 4-plant scenes, 300-step episodes, seed 100, 30 x 400
# evaluation) on the default task, with the fast training loop (add scene=paper_task
# sensor=paper_task for the paper's task): the env steps in its own process while the learner uses the
# other core (train.collector=async), the update's forward passes in bfloat16
# (agent.precision), batches of 256 every 8 frames (the paper's 32 sampled transitions per
# frame), the replay buffer holding the observation map as uint8 counts, and the action
# mask. A fresh scene per episode makes the env cost about twice what a scene pool does,
# so here the learner keeps the paper's replay ratio at no cost in frames per second.
# Measured on 2 CPU cores: docs/performance.md and docs/concepts/learning.md.
env:
  num_envs: 4
  max_steps: 300
  scene_pool: null
  observation_map:
    dtype: uint8
seed: 100
agent:
  action_mask: true
  precision: bf16
  batch_size: 256
  updates_per_frame: 0.125    # one update of 256 every 8 frames
  replay_start: 1000
  lr: 2.5e-4                  # larger batches, fewer steps: about sqrt(8) x the paper's 1e-4
  target_every: 1             # tau 0.01 every update: a target time constant of ~800 frames (the paper: 2,000)
  tau: 0.01
train:
  total_frames: 90000         # about 30 minutes on 2 CPU cores
  collector: async
  steps_per_batch: 2          # 8 frames a batch: one update per batch, so collecting and learning overlap whole
  checkpoint_every: 10000
  keep_every: 20000
  log_every: 1000
  # the greedy policy on 8 validation episodes every 10,000 frames (67 s each on 2 loaded cores), the
  # best kept as checkpoints/best.pt: evaluated policies swing between 0.53 and 0.87 ROI
  # coverage from one kept checkpoint to the next (docs: networks and learning)
  validate_every: 10000
validation:
  backtrack_mask: true        # as its policies are evaluated (vpp-eval env.backtrack_mask=true): a greedy policy without it loops
eval:
  episodes: 30
  steps: 400
