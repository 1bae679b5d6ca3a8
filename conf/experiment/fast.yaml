# @package _global_
# The paper's task (fresh 4-plant scenes, 300-step episodes, seed 100, 30 x 400 evaluation)
# with the fast training loop: the env steps in its own process while the learner uses the
# other core (train.collector=async), the update's forward passes in bfloat16
# (agent.precision), batches of 256 every 16 frames (16 sampled transitions per frame, half
# the paper's ratio), the replay buffer holding the observation map as uint8 counts, and
# the action mask. Measured on 2 CPU cores: docs/performance.md and docs/concepts/learning.md.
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
  updates_per_frame: 0.0625   # one update of 256 every 16 frames
  replay_start: 1000
  lr: 2.5e-4                  # larger batches, fewer steps: about sqrt(8) x the paper's 1e-4
  target_every: 1             # tau 0.01 every update: the target's time constant ~1,600 frames
  tau: 0.01
train:
  total_frames: 160000
  collector: async
  checkpoint_every: 10000
  keep_every: 20000
  log_every: 1000
eval:
  episodes: 30
  steps: 400
