"""Throughput of the whole training loop (``vpp.agents.trainer.train``), one lever at a time.

Each setting runs the real loop, the default env (the paper's world, four plants, four
environments; a pool of 4 scenes so resets do not recompute observability) and the real
learner (the paper's O + T network, prioritized replay, Double DQN), first for
``--warmup`` frames (kernels compiled, the buffer past ``replay_start``, the worker
process started), then for ``--frames`` frames, which are timed. It prints one JSON
object per setting:

``setting``, ``device``, ``num_envs``, ``batch_size``, ``updates_per_frame``,
``samples_per_frame`` (batch x updates per frame: the replay ratio, the paper's is 32),
``precision``, ``map_dtype``, ``collector``, ``threads`` (the learner's), ``frames_per_s``,
``env_ms_per_frame`` (time the loop waited for the collector: the whole env step with a
``sync`` collector, only the part the learner did not hide with ``async``),
``learner_ms_per_frame``, ``other_ms_per_frame`` (storing, priorities, logging),
``bytes_per_transition`` (what the replay buffer holds per stored transition).

The settings: ``paper`` (sync, fp32, batch 32 every frame, float maps), each lever alone
(``bf16``, ``batch256``: batch 256 every 8 frames, ``uint8``, ``async``, and
``async_steps8``: async with batches of 8 steps), the combination ``fast`` that
``experiment=fast`` ships (the paper's 32 sampled transitions per frame), the same with
float32 maps (``fast_float32``), the default short run's ``default`` (16 per frame), and
``env_only`` (no learning: the env's cost per frame on one core). Every setting uses a
pool of 4 scenes; with a fresh scene per episode (``experiment=fast``'s task) the env
costs about twice as much per frame.

    python benchmarks/train_loop.py [--frames 400] [--warmup 300] [--settings paper bf16 ...]
    python benchmarks/train_loop.py --device cuda --num-envs 16 256 1024
"""

from __future__ import annotations

import argparse
import functools
import json
import tempfile
import time

import torch

import vpp
from vpp.agents import DQNAgent, DQNConfig
from vpp.agents.trainer import TrainConfig, train
from vpp.models import build_qnet

_NETWORK = {"o": {}, "t": {}}  # conf/network/ot.yaml: the paper's O + T modules
_REWARD = {"terms": {"roi": 200.0, "occupied": 1.0, "visit": 100.0}, "scale": 0.001}

#: experiment=fast's learner and loop (conf/experiment/fast.yaml): 256 every 8 frames
_FAST_AGENT = {"precision": "bf16", "batch_size": 256, "updates_per_frame": 1 / 8, "target_every": 1}
_FAST_TRAIN = {"collector": "async", "steps_per_batch": 2}
#: the default short run's (conf/train.yaml): 256 every 16 frames, 4 steps a batch
_DEFAULT_AGENT = _FAST_AGENT | {"updates_per_frame": 1 / 16}
_DEFAULT_TRAIN = {"collector": "async", "steps_per_batch": 4}

#: setting -> (agent overrides, train overrides, map dtype)
SETTINGS: dict[str, tuple[dict, dict, str]] = {
    "paper": ({}, {}, "float32"),
    "bf16": ({"precision": "bf16"}, {}, "float32"),
    "batch256": ({"batch_size": 256, "updates_per_frame": 1 / 8}, {}, "float32"),
    "uint8": ({}, {}, "uint8"),
    "async": ({}, {"collector": "async"}, "float32"),
    "async_steps8": ({}, {"collector": "async", "steps_per_batch": 8}, "float32"),
    "fast": (_FAST_AGENT, _FAST_TRAIN, "uint8"),
    "fast_float32": (_FAST_AGENT, _FAST_TRAIN, "float32"),
    "default": (_DEFAULT_AGENT, _DEFAULT_TRAIN, "uint8"),
    "env_only": ({"replay_start": 10**9}, {"threads": 1}, "float32"),
}


def _env_factory(num_envs: int, device: str, map_dtype: str):
    return functools.partial(
        vpp.make_env,
        num_envs=num_envs,
        device=device,
        scene_pool=4,
        reward=_REWARD,
        observation_map={"dtype": map_dtype},
    )


def measure(setting: str, num_envs: int, device: str, frames: int, warmup: int, threads: int | None) -> dict:
    agent_over, train_over, map_dtype = SETTINGS[setting]
    factory = _env_factory(num_envs, device, map_dtype)
    env = factory(seed=0)
    shapes = {k: tuple(env.observation_spec[k].shape[1:]) for k in ("observation_map", "pose_history")}
    net = build_qnet(_NETWORK, shapes, int(env.action_spec.space.n))
    batch = int(agent_over.get("batch_size", 32))
    over = {"replay_start": max(batch, warmup // 2), **agent_over}
    config = DQNConfig(**{"action_mask": True, "capacity": 20_000, **over})
    agent = DQNAgent(net, net.in_keys, env.action_spec, config, device=device)
    train_config = TrainConfig(
        total_frames=warmup + frames,
        checkpoint_every=10**9,
        log_every=10**9,
        progress=False,
        **{"threads": threads, **train_over},
    )
    timing: dict[str, float] = {}
    marks: dict[str, object] = {}

    def on_batch(done: int) -> None:
        if done >= warmup and "start" not in marks:
            marks.update(start=time.perf_counter(), frames=done, timing=dict(timing))

    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    with tempfile.TemporaryDirectory() as out:
        summary = train(
            env, agent, list(net.in_keys), train_config, out, on_batch=on_batch, env_factory=factory, timing=timing
        )
    sync()
    end = time.perf_counter()
    env.close()
    start_timing: dict = marks["timing"]  # type: ignore[assignment]
    measured = summary["frames"] - int(marks["frames"])  # type: ignore[arg-type]
    # The run's end (checkpoint, shutdown) is outside the measured batches: use the parts.
    parts = {k: timing[k] - start_timing.get(k, 0.0) for k in ("collect_s", "store_s", "learn_s")}
    loop_s = sum(parts.values())
    stored = agent.buffer.storage
    nbytes = sum(t.numel() * t.element_size() for t in stored._storage.values(True, True)) if len(stored) else 0
    return {
        "setting": setting,
        "device": device,
        "num_envs": num_envs,
        "batch_size": config.batch_size,
        "updates_per_frame": config.updates_per_frame if setting != "env_only" else 0.0,
        "samples_per_frame": config.batch_size * config.updates_per_frame if setting != "env_only" else 0.0,
        "precision": config.precision,
        "map_dtype": map_dtype,
        "collector": train_config.collector,
        "threads": train_config.learner_threads() or torch.get_num_threads(),
        "frames": measured,
        "frames_per_s": round(measured / loop_s, 2),
        "env_ms_per_frame": round(parts["collect_s"] / measured * 1e3, 2),
        "learner_ms_per_frame": round(parts["learn_s"] / measured * 1e3, 2),
        "other_ms_per_frame": round(parts["store_s"] / measured * 1e3, 2),
        "bytes_per_transition": round(nbytes / stored._storage.shape[0]) if len(stored) else 0,
        "wall_s": round(end - float(marks["start"]), 1),  # type: ignore[arg-type]
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=400, help="timed frames per setting")
    parser.add_argument("--warmup", type=int, default=300, help="frames before the timing starts")
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    parser.add_argument("--num-envs", type=int, nargs="+", default=[4])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=None, help="learner threads (default: as the setting says)")
    args = parser.parse_args()
    default_threads = torch.get_num_threads()
    for num_envs in args.num_envs:
        for setting in args.settings:
            torch.set_num_threads(default_threads)  # train() may lower it for the async collector
            row = measure(setting, num_envs, args.device, args.frames, args.warmup, args.threads)
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
