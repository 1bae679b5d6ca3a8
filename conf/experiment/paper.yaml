# @package _global_
# The paper's setting: fresh random 4-plant scenes every episode, 300-step episodes, the
# reference's hyper-parameters, 1,500 episodes; evaluation over 30 episodes of 400 steps.
# Hours on a CPU; use device=cuda where a GPU is available.
env:
  num_envs: 4
  max_steps: 300
  scene_pool: null
  observation_map:
    dtype: float32    # what the reference stored (uint8 counts give the network the same input)
seed: 100
agent:
  action_mask: false  # the reference does not mask refused moves
  # the reference's learner: fp32, batch 32, one update per frame, tau 0.01 every 20 updates
  precision: fp32
  batch_size: 32
  updates_per_frame: 1.0
  replay_start: 64
  lr: 1.0e-4
  target_every: 20
train:
  collector: sync     # collecting and learning take turns, as in the reference
  steps_per_batch: 1
  total_frames: 450000
  checkpoint_every: 10000
  log_every: 1000
eval:
  episodes: 30
  steps: 400
