"""Steps per second of the robot-arm env (``vpp.make_arm_env``), random actions.

Prints one JSON object per configuration with ``batch``, ``resolution``, ``image``,
``sensing``, ``control``, ``build_s`` (PyBullet worlds and meshes), ``reset_s`` and ``env_steps_per_s``
(whole transformed steps: inverse kinematics, the path check, joint control, the RGB-D frame, the belief insertion, the
observation map and the reward), and ``executed`` (the share of moves the arm could make).

    python benchmarks/arm_step.py [--steps 50]
"""

from __future__ import annotations

import argparse
import json
import time

import torch

import vpp


def measure(steps: int, batch: int, resolution: float, image: tuple[int, int], sensing: str, control: str) -> dict:
    start = time.perf_counter()
    arm = {"resolution": resolution, "image": image, "sensing": sensing, "control": control}
    env = vpp.make_arm_env(num_envs=batch, arm=arm)
    build = time.perf_counter() - start
    start = time.perf_counter()
    td = env.reset()
    reset = time.perf_counter() - start
    generator = torch.Generator().manual_seed(0)
    collisions = 0
    start = time.perf_counter()
    for _ in range(steps):
        td.set("action", torch.randint(10, (batch,), generator=generator))
        out = env.step(td)
        collisions += int(out["next", "collision"].sum())
        td = env.step_mdp(out) if hasattr(env, "step_mdp") else out["next"]
    elapsed = time.perf_counter() - start
    env.close()
    return {
        "batch": batch,
        "resolution": resolution,
        "image": list(image),
        "sensing": sensing,
        "control": control,
        "build_s": round(build, 2),
        "reset_s": round(reset, 3),
        "env_steps_per_s": round(steps * batch / elapsed, 1),
        "executed": round(1 - collisions / (steps * batch), 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=50)
    args = parser.parse_args()
    for batch, resolution, image, sensing, control in [
        (1, 0.01, (64, 48), "raycast", "position"),
        (1, 0.01, (64, 48), "raycast", "teleport"),
        (1, 0.01, (64, 48), "render", "position"),
        (4, 0.01, (64, 48), "raycast", "position"),
    ]:
        print(json.dumps(measure(args.steps, batch, resolution, image, sensing, control)))


if __name__ == "__main__":
    main()
