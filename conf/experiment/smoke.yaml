# @package _global_
# Seconds long, on a tiny coarse world: for tests and for trying a change.
defaults:
  - override /scene: small

env:
  num_envs: 2
  max_steps: 20
  scene_pool: 2
agent:
  batch_size: 16
  updates_per_frame: 1.0
  replay_start: 32
  capacity: 2000
  eps_frames: 100
  beta_frames: 200
train:
  collector: sync      # no worker process to start for a seconds-long run
  steps_per_batch: 1
  total_frames: 120
  checkpoint_every: 40
  log_every: 20
  progress: false
eval:
  episodes: 2
  steps: 10
