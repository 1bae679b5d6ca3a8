#!/usr/bin/env bash
# Tutorial 6: a sweep as SLURM jobs (Hydra's submitit launcher), each job training on a GPU.
# Needs `pip install "vpp[slurm]"` and a SLURM login node; edit the partition below.
set -euo pipefail

LAUNCHER=(hydra/launcher=slurm hydra.launcher.partition=gpu hydra.launcher.timeout_min=720)
TRAIN=(experiment=paper device=cuda)
if [[ "${VPP_TUTORIAL_SMOKE:-0}" == 1 ]]; then
  # The test suite has no cluster and no GPU: the same sweep through submitit's local
  # executor (jobs as local processes, with submitit's pickling, logs and result files).
  LAUNCHER=(hydra/launcher=submitit_local hydra.launcher.timeout_min=10)
  TRAIN=(experiment=smoke device=cpu train.total_frames=60 train.checkpoint_every=60)
fi

# Two seeds of the paper's agent, one SLURM job each; vpp-train returns when they finish.
vpp-train -m "${LAUNCHER[@]}" "${TRAIN[@]}" seed=0,1 hydra.sweep.dir=runs/cluster_sweep

# Each job's run directory holds its config, metrics, checkpoints and evaluation;
# .submitit/ holds SLURM's (or the local executor's) stdout and stderr per job.
ls runs/cluster_sweep
for job in runs/cluster_sweep/[0-9]*; do
  python -c "import json; s=json.load(open('$job/summary.json')); print('$job', s['frames'], 'frames,', round(s['fps'], 1), 'frames/s')"
done
