# @package _global_
# The paper's setting: fresh random 4-plant scenes every episode, 300-step episodes, the
# reference's hyper-parameters, 1,500 episodes; evaluation over 30 episodes of 400 steps.
# Hours on a CPU; use device=cuda where a GPU is available.
env:
  num_envs: 4
  max_steps: 300
  scene_pool: null
seed: 100
agent:
  action_mask: false  # the reference does not mask refused moves
train:
  total_frames: 450000
  checkpoint_every: 10000
  log_every: 1000
eval:
  episodes: 30
  steps: 400
