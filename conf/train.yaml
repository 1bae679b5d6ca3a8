# vpp-train: Double DQN with prioritized replay on the P3D environment, then a greedy
# evaluation against a random policy on the same scenes, with a coverage plot.
# The default is a short run (well under 15 minutes on 2 CPU cores); experiment=paper is
# the paper's budget, experiment=smoke a seconds-long run on a tiny world.
defaults:
  - env: p3d
  - scene: default
  - sensor: default
  - reward: paper
  - network: ot
  - agent: ddqn_per
  - logger: csv
  - _self_
  - optional experiment: null

seed: 0
device: cpu            # cuda moves the env, the network and the replay buffer there
resume: false          # continue from <run dir>/checkpoints/last.pt (use with hydra.run.dir=...)
init_from: null        # start both Q-networks from a vpp-train checkpoint or a policy file (pretrained: vpp's own); optimiser, schedules and replay start fresh

env:
  num_envs: 4
  scene_pool: 16       # the short run reuses 16 layouts (observability is cached per layout)
  observation_map:
    dtype: uint8       # the replay buffer keeps cell counts: a quarter of the bytes, the same network input

agent:
  # The short run acts only among the actions that change the pose (the env's action_mask):
  # at 6,000 frames its greedy policy found 0.275 of the ROI against 0.046 unmasked (eval
  # seed 1000; docs: networks and learning). experiment=paper keeps the reference's false.
  action_mask: true
  # The fast training loop (docs: performance, the training loop; experiment=fast is the
  # same on the paper's episodes): bfloat16 forward passes, one update of 256 every 16 frames
  # (16 sampled transitions per frame: with the scene pool's cheap resets the env makes
  # ~100 frames/s on one core, and this ratio keeps the learner on the other core as fast),
  # with the learning rate and target cadence to match. experiment=paper restores the
  # reference's learner.
  precision: bf16
  batch_size: 256
  updates_per_frame: 0.0625
  replay_start: 1000
  lr: 2.5e-4
  target_every: 1

reward:
  # The paper's weights give rewards of 1e3 to 1e4 per step; scaled down for the learner.
  # At the same 6,000 frames its training episodes found 0.50-0.74 of the ROI against
  # 0.28-0.43 unscaled (docs: networks and learning).
  scale: 0.001

train:
  total_frames: 45000  # about 8 minutes of training on 2 CPU cores with the fast loop
  checkpoint_every: 5000
  log_every: 1000
  save_buffer: false
  progress: true
  keep_every: null     # also keep checkpoints/frames_<N>.pt every so many frames
  collector: async     # sync (this process), async (the env in its own process), ray (Ray actors)
  workers: 1           # env processes (async) or Ray actors (ray)
  steps_per_batch: 4   # env steps per collector batch of every env: 16 frames, one update per batch (overlap)
  sync_every: 1        # learner updates between weight pushes (ray; async shares CPU weights in memory)
  threads: null        # learner torch threads (null: default; async: the cores the workers leave)
  ray_address: null    # collector=ray: a cluster address ("auto"); null starts a local Ray
  validate_every: null # frames between validations of the greedy policy (below); the best is kept as checkpoints/best.pt

eval:
  episodes: 4          # one episode per environment, the same scenes for every policy
  steps: 200
  seed: 1000

validation:            # with train.validate_every: the greedy policy's ROI coverage (observable cells) on the same episodes each time
  episodes: 8
  steps: 300
  seed: 2000           # episodes of their own: not vpp-eval's (seed 0) nor the closing evaluation's (eval.seed)
  backtrack_mask: null # true: validate with env.backtrack_mask (a masked agent), as its evaluation will run; null: as env

hydra:
  run:
    dir: outputs/train/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/train_multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
