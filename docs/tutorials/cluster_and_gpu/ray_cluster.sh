#!/usr/bin/env bash
# Tutorial 6, part 2: collector workers on a Ray cluster, the learner on this machine.
# Needs `pip install "vpp[ray]"` on every node. Start the cluster first (once):
#   head node:     ray start --head --port=6379
#   each worker:   ray start --address=<head node's address>:6379
# then run this script on the head node.
set -euo pipefail

TRAIN=(experiment=fast train.collector=ray train.workers=8 train.ray_address=auto)
if [[ "${VPP_TUTORIAL_SMOKE:-0}" == 1 ]]; then
  # The test suite has no cluster: a local Ray instance with two workers, a tiny world.
  TRAIN=(experiment=smoke train.collector=ray train.workers=2 train.total_frames=60)
fi

# Each worker is a Ray actor stepping its own env.num_envs environments with the latest
# weights (pushed every train.sync_every updates); the learner here trains on all of them.
vpp-train "${TRAIN[@]}" hydra.run.dir=runs/ray_run
python -c "import json; s=json.load(open('runs/ray_run/summary.json')); print(s['frames'], 'frames from the Ray workers at', round(s['fps'], 1), 'frames/s')"
