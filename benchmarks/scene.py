"""Scene-layer timings: one JSON line.

- ``plant_generation_s``: one procedural ``default`` plant at 1 cm (mean over seeds, after a warm-up).
- ``scene_assembly_s``: one default scene (4 plants, 4 x 4 x 1.5 m at 1 cm, 24 M cells), its
  templates already cached (mean and max over seeds); ``scene_cold_s``: the first scene,
  generating its plants.
- ``vg07_6_load_s``: loading the reference plant at 1 cm, when ``$VPP_DATA/vg07_6`` has it.

Run: ``.venv/bin/python benchmarks/scene.py [--repeats N]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import torch

from vpp.scene import PlantParams, SceneConfig, generate_plant, make_scene
from vpp.scene.loaders import load_vg07_6

DATA = Path(os.environ.get("VPP_DATA", "data")) / "vg07_6"  # the folder holding vg07_6/


def _timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()

    params = PlantParams.preset("default")
    generate_plant(params, 0.01, seed=1000)  # warm-up: imports, compiled voxelizer
    plant = [_timed(lambda s=s: generate_plant(params, 0.01, seed=s)) for s in range(args.repeats)]

    config = SceneConfig()
    cold = _timed(lambda: make_scene(config, seed=0))
    for s in range(config.plant_variants):  # fill the template cache: every variant exists
        make_scene(SceneConfig(num_plants=8), seed=s)
    scene = [_timed(lambda s=s: make_scene(config, seed=s)) for s in range(1, args.repeats + 1)]

    result = {
        "benchmark": "scene",
        "torch_threads": torch.get_num_threads(),
        "plant_generation_s": round(statistics.mean(plant), 4),
        "plant_generation_max_s": round(max(plant), 4),
        "scene_assembly_s": round(statistics.mean(scene), 4),
        "scene_assembly_max_s": round(max(scene), 4),
        "scene_cold_s": round(cold, 4),
        "world_cells": 400 * 400 * 150,
    }
    if DATA.is_dir():
        result["vg07_6_load_s"] = round(_timed(lambda: load_vg07_6(DATA, resolution=0.01)), 4)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
