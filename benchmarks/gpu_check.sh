#!/usr/bin/env bash
# The CUDA path in one go, for a GPU machine lent for a few minutes (at most 8 minutes):
# the CUDA tests, then benchmarks/camera.py, env_step.py and train_loop.py at B = 16, 256
# and 1024. JSON lines go to stdout and, when $OUT is set, to $OUT/gpu_check.jsonl, with
# the test log and nvidia-smi's view beside them.
#
#     bash benchmarks/gpu_check.sh            # from the repository root
#
# Set-up: the machine needs torch 2.14.1, torchrl 0.14.1, tensordict and warp-lang (see
# pyproject.toml). Where vpp is not importable yet it is installed from this checkout
# without its dependencies; wheels of missing dependencies, downloaded beforehand into
# .whl/ (git-ignored), are installed from there without an index.
# Targets on one H100 (issue: training throughput): >= 50,000 env-steps/s at B = 1024,
# training >= 2,000 frames/s.
set -uo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-}"
log() { if [ -n "$out" ]; then tee -a "$out/$1"; else cat; fi; }
stage() { echo "== $* ($(date +%T))" >&2; }

if [ -d .whl ] && ls .whl/*.whl >/dev/null 2>&1; then
  python -m pip install --no-index --find-links .whl .whl/*.whl -q 2>&1 | tail -3 >&2
fi
python -c "import vpp" 2>/dev/null || python -m pip install --no-deps --no-build-isolation -e . -q 2>&1 | tail -3 >&2
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv 2>&1 | log nvidia-smi.txt >&2
python -c "import torch, warp as wp; wp.init(); print('torch', torch.__version__, 'cuda', torch.cuda.is_available())" >&2

status=0
stage "CUDA tests"
timeout 150 python -m pytest -q -p no:xdist -p no:cacheprovider -k "cuda or device" \
  tests/sensor tests/world tests/transforms tests/envs tests/agents/test_trainer.py tests/agents/test_dqn.py 2>&1 | tail -25 | log gpu_tests.txt >&2 || status=1

stage "camera"
timeout 90 python benchmarks/camera.py --steps 10 --batches --cuda-batches 16 256 1024 | log gpu_check.jsonl || status=1
stage "env step"
timeout 120 python benchmarks/env_step.py --steps 10 --batches --cuda-batches 16 256 1024 | log gpu_check.jsonl || status=1
stage "training loop"
timeout 150 python benchmarks/train_loop.py --device cuda --num-envs 16 256 1024 --frames 2048 --warmup 1024 \
  --settings paper bf16 batch256 | log gpu_check.jsonl || status=1
stage "done (status $status)"
exit $status
