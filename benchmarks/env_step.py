"""Full environment-step throughput of the transformed P3D env (``vpp.make_env``).

Prints one JSON object per configuration (CPU with B = 1 and 16; CUDA with B = 1, 16 and
256 when a GPU is present) with the keys ``device``, ``batch``, ``env_steps_per_s``,
``ms_per_env_step`` (wall time of one batched ``env.step`` plus ``step_mdp``, as a
collector does, divided by B), ``stages`` (seconds per batched step in each stage),
``reset_s_per_env``, ``mem_mb_per_env`` (peak memory growth per environment, resets
included) and ``resident_mb_per_env`` (what stays allocated while stepping).

The stages are timed by wrapping the env's own pieces: ``camera`` (the depth frame and
belief update), ``coverage`` (found-cell gathers), ``observation_map``, ``pose_history``,
``visit_map``, ``reward``, and ``other`` (the rest: moves, TorchRL's step bookkeeping,
``StepCounter``, ``RewardSum``, ``InitTracker``). The env is the default one (the paper's
world, four plants, 80 x 60 camera, 36 x 18 x 5 observation map) with random actions, and
a pool of 4 scenes so that resets do not recompute observability for every environment.

    python benchmarks/env_step.py [--steps 30] [--batches 1 16] [--cuda-batches 1 16 256]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import defaultdict

import torch
from process_memory import reset_peak, status_mb
from torchrl.envs.utils import step_mdp

import vpp

_STAGE_OF_TRANSFORM = {
    "ObservationMap": "observation_map",
    "PoseHistory": "pose_history",
    "VisitMap": "visit_map",
    "ExplorationReward": "reward",
}


class StageClock:
    """Wall time per stage; wraps callables so that each call adds to its stage."""

    def __init__(self, device: torch.device) -> None:
        self.device = device
        self.seconds: dict[str, float] = defaultdict(float)
        self.active = False

    def _sync(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)

    def wrap(self, obj, name: str, stage: str) -> None:
        inner = getattr(obj, name)

        def timed(*args, **kwargs):
            if not self.active:
                return inner(*args, **kwargs)
            self._sync()
            start = time.perf_counter()
            out = inner(*args, **kwargs)
            self._sync()
            self.seconds[stage] += time.perf_counter() - start
            return out

        setattr(obj, name, timed)


def _warm_up() -> None:
    """One tiny env first, so torch's, Warp's and the kernels' one-off memory is not charged."""
    tiny = {"world_size": [1.2, 1.2, 0.8], "resolution": 0.04, "num_plants": 1, "wall_margin": 0.1}
    env = vpp.make_env(num_envs=1, scene=tiny | {"plant_variants": 2})
    env.rand_step(env.reset())


def run(device: str, batch: int, steps: int) -> dict:
    dev = torch.device(device)
    if dev.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
        base = torch.cuda.memory_allocated()
    else:
        reset_peak()
        base = status_mb("VmRSS")
    env = vpp.make_env(num_envs=batch, device=device, scene_pool=4, max_steps=10_000)
    clock = StageClock(dev)
    clock.wrap(env.base_env.camera, "scan", "camera")
    clock.wrap(env.base_env, "_coverage_counts", "coverage")
    for transform in env.transform:
        stage = _STAGE_OF_TRANSFORM.get(type(transform).__name__)
        if stage is not None:
            clock.wrap(transform, "_step", stage)
    start = time.perf_counter()
    td = env.reset()
    reset_s = time.perf_counter() - start
    gen = torch.Generator().manual_seed(0)
    times = []
    for step in range(steps + 3):
        td["action"] = torch.randint(0, 10, (batch,), generator=gen).to(dev)
        clock.active = step >= 3  # the first steps include kernel compilation
        clock._sync()
        t = time.perf_counter()
        td = step_mdp(env.step(td))
        clock._sync()
        if step >= 3:
            times.append(time.perf_counter() - t)
    if dev.type == "cuda":
        mem = (torch.cuda.max_memory_allocated() - base) / 2**20
        resident = (torch.cuda.memory_allocated() - base) / 2**20
    else:
        mem, resident = status_mb("VmHWM") - base, status_mb("VmRSS") - base
    mean = sum(times) / len(times)
    stages = {k: v / len(times) for k, v in clock.seconds.items()}
    stages["other"] = max(0.0, mean - sum(stages.values()))
    return {
        "device": device,
        "batch": batch,
        "env_steps_per_s": round(batch / mean, 1),
        "ms_per_env_step": round(mean / batch * 1e3, 3),
        "stages": {k: round(v, 5) for k, v in stages.items()},
        "stage_share": {k: round(v / mean, 3) for k, v in stages.items()},
        "reset_s_per_env": round(reset_s / batch, 3),
        "mem_mb_per_env": round(mem / batch, 1),
        "resident_mb_per_env": round(resident / batch, 1),
        "threads": torch.get_num_threads(),
        "cpus": os.cpu_count(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--batches", type=int, nargs="*", default=[1, 16])
    parser.add_argument("--cuda-batches", type=int, nargs="*", default=[1, 16, 256])
    args = parser.parse_args()
    _warm_up()
    for batch in args.batches:
        print(json.dumps(run("cpu", batch, args.steps)), flush=True)
    if torch.cuda.is_available():
        for batch in args.cuda_batches:
            print(json.dumps(run("cuda", batch, args.steps)), flush=True)


if __name__ == "__main__":
    main()
