#!/usr/bin/env bash
# Tutorial 1: train the paper's agent, then evaluate it against the four baselines on the
# same episodes. Run it from any folder; everything goes to ./runs/.
set -euo pipefail

if [[ "${VPP_TUTORIAL_SMOKE:-0}" == 1 ]]; then  # the test suite: a tiny world, seconds long
  TRAIN=(experiment=smoke)
  EVAL=(episodes=2 steps=10 scene=small)
else                                            # the paper: hours on a CPU (device=cuda helps)
  TRAIN=(experiment=paper)
  EVAL=(episodes=30 steps=400)
fi

# 1. Train. The run directory gets the resolved config, the CSV metrics, checkpoints and a
#    first greedy-vs-random evaluation with its coverage plot.
vpp-train "${TRAIN[@]}" hydra.run.dir=runs/train

# 2. Evaluate the checkpoint (greedy, and with the paper's epsilon 0.15) beside the
#    baselines. Every policy plays the same scenes from the same start poses.
vpp-eval "policy=[learned,random,perimeter,greedy_gain,rvp]" \
  checkpoint=runs/train/checkpoints/last.pt "epsilon=[0,0.15]" \
  "${EVAL[@]}" seed=0 progress=false hydra.run.dir=runs/eval

# 3. The results: a Markdown table, a JSON summary, per-step CSV and the figures.
cat runs/eval/results.md
ls runs/eval
