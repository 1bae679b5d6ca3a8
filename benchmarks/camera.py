"""Camera update throughput: one depth frame per environment-step into an ideal belief.

Prints one JSON object per configuration (CPU with B = 1 and 16; CUDA with B = 1, 16 and
256 when a GPU is present; then the OctoMap-mode belief with depth noise, B = 1 and 4),
with the keys ``device``, ``batch``, ``mode``, ``ms_per_env_step``
(wall time of one batched ``DepthCamera.scan`` divided by B), ``rays_per_s``,
``mem_mb_per_env`` (peak memory growth while the belief exists and scans run, per env)
and ``cells_per_ray`` (average traversal length, to compare machines and scenes).

The scene is the default world (4 m x 4 m x 1.5 m at 1 cm, 4 procedural plants), the
camera the paper's (80 x 60 rays, 80 x 60 deg, 3 m). Each environment walks like an agent:
0.2 m moves along its camera axes or 15 deg turns, never into a plant box or out of the
world, so consecutive views overlap as in training.

    python benchmarks/camera.py [--steps 30] [--batches 1 16] [--cuda-batches 1 16 256]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import torch
from process_memory import reset_peak, status_mb

from vpp.scene import SceneConfig, make_scene
from vpp.sensor import DepthCamera, PinholeCamera, pack_labels, rotation_from_ypr
from vpp.world import BeliefMap


def random_walk_step(position, ypr, boxes, upper, gen):
    """One random move per environment (translation along a camera axis or a turn)."""
    B = position.shape[0]
    action = torch.randint(0, 10, (B,), generator=gen)
    rot = rotation_from_ypr(ypr.double())
    new_pos, new_ypr = position.clone(), ypr.clone()
    move = action < 6
    axis, sign = (action // 2).clamp(max=2), torch.where(action % 2 == 0, 1.0, -1.0)
    step = rot[torch.arange(B), :, axis] * (0.2 * sign).unsqueeze(-1).double()
    new_pos[move] = (position + step.to(position.dtype))[move]
    turn = ~move
    which = torch.where(action < 8, 1, 0)  # pitch for 6, 7; yaw for 8, 9
    delta = torch.where(action % 2 == 0, 1.0, -1.0) * math.radians(15)
    new_ypr[turn, which[turn]] += delta[turn].to(ypr.dtype)
    new_ypr[:, 1] = new_ypr[:, 1].clamp(-math.radians(60), math.radians(60))
    inside = ((new_pos > 0.05) & (new_pos < upper - 0.05)).all(-1)
    in_box = ((new_pos[:, None] >= boxes[:, :, 0]) & (new_pos[:, None] <= boxes[:, :, 1])).all(-1).any(-1)
    ok = inside & ~in_box
    return torch.where(ok.unsqueeze(-1), new_pos, position), new_ypr


def start_poses(boxes, upper, gen):
    B = boxes.shape[0]
    pos = torch.empty(B, 3, dtype=torch.float64)
    for b in range(B):
        while True:
            p = torch.rand(3, generator=gen, dtype=torch.float64) * (upper - 0.2) + 0.1
            if not ((p >= boxes[b, :, 0]) & (p <= boxes[b, :, 1])).all(-1).any():
                pos[b] = p
                break
    ypr = torch.zeros(B, 3, dtype=torch.float64)
    ypr[:, 0] = torch.rand(B, generator=gen, dtype=torch.float64) * 2 * math.pi
    return pos, ypr


def _warm_up() -> None:
    """Load the kernel once, so its one-off memory is not charged to the first configuration."""
    tiny = make_scene(SceneConfig(world_size=(1.0, 1.0, 1.0), resolution=0.05, num_plants=1, wall_margin=0.05), 0)
    belief = BeliefMap(tiny.ground_truth.geometry, batch_size=1)
    belief.reset(tiny.ground_truth.labels)
    DepthCamera(PinholeCamera(width=4, height=3)).scan(belief, torch.full((1, 3), 0.1), torch.zeros(1, 3))


def run(device: str, batch: int, steps: int, scenes: list, mode: str = "ideal") -> dict:
    gen = torch.Generator().manual_seed(0)  # the walk: the same in every mode
    noise = torch.Generator(device=device).manual_seed(1)
    geometry = scenes[0].ground_truth.geometry
    truths = torch.stack([scenes[b % len(scenes)].ground_truth.labels for b in range(batch)])
    boxes = torch.stack([scenes[b % len(scenes)].collision_boxes for b in range(batch)])
    upper = torch.tensor(geometry.upper, dtype=torch.float64)
    camera = DepthCamera(PinholeCamera(), depth_noise_std=0.005 if mode == "probabilistic" else 0.0)
    if device == "cuda":
        torch.cuda.reset_peak_memory_stats()
        base = torch.cuda.memory_allocated()
    else:
        reset_peak()
        base = status_mb("VmRSS")
    belief = BeliefMap(geometry, batch_size=batch, mode=mode, device=device)
    packed = None
    if mode == "ideal":
        belief.reset(truths.to(device))
    else:
        packed = pack_labels(truths.to(device))  # once per scene, as an environment would
    pos, ypr = start_poses(boxes, upper, gen)
    times, cells = [], 0
    for step in range(steps + 3):
        if device == "cuda":
            torch.cuda.synchronize()
        t = time.perf_counter()
        scan = camera.scan(belief, pos.to(device), ypr.to(device), ground_truth=packed, generator=noise)
        if device == "cuda":
            torch.cuda.synchronize()
        if step >= 3:  # the first frames include kernel compilation and cache warm-up
            times.append(time.perf_counter() - t)
        cells += int(scan.new_counts.sum())
        pos, ypr = random_walk_step(pos, ypr, boxes, upper, gen)
    mem = (torch.cuda.max_memory_allocated() - base) / 2**20 if device == "cuda" else status_mb("VmHWM") - base
    mean = sum(times) / len(times)
    rays = batch * camera.camera.num_rays
    return {
        "device": device,
        "batch": batch,
        "mode": mode,
        "ms_per_env_step": round(mean / batch * 1e3, 3),
        "rays_per_s": round(rays / mean),
        "mem_mb_per_env": round(mem / batch, 2),
        "new_cells_per_env_step": round(cells / (steps + 3) / batch),
        "threads": torch.get_num_threads(),
        "cpus": os.cpu_count(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--batches", type=int, nargs="*", default=[1, 16])
    parser.add_argument("--cuda-batches", type=int, nargs="*", default=[1, 16, 256])
    parser.add_argument("--scenes", type=int, default=4, help="distinct scenes, tiled over the batch")
    parser.add_argument(
        "--probabilistic-batches", type=int, nargs="*", default=[1, 4], help="OctoMap-mode belief, 5 mm depth noise"
    )
    args = parser.parse_args()
    scenes = [make_scene(SceneConfig(), seed=s) for s in range(args.scenes)]
    _warm_up()
    for batch in args.batches:
        print(json.dumps(run("cpu", batch, args.steps, scenes)), flush=True)
    for batch in args.probabilistic_batches:
        print(json.dumps(run("cpu", batch, args.steps, scenes, mode="probabilistic")), flush=True)
    if torch.cuda.is_available():
        for batch in args.cuda_batches:
            print(json.dumps(run("cuda", batch, args.steps, scenes)), flush=True)
        for batch in args.probabilistic_batches:
            print(json.dumps(run("cuda", batch, args.steps, scenes, mode="probabilistic")), flush=True)


if __name__ == "__main__":
    main()
