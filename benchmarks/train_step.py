"""Cost of one learner update (``DQNAgent.update``) with the paper's network, by stage.

Prints one JSON object per device (CPU; CUDA too when a GPU is present) with the keys
``device``, ``threads``, ``batch``, ``params``, ``update_ms`` (one whole gradient step, as
the trainer calls it) and ``stages_ms``: ``sample`` (prioritized replay draw),
``loss_backward`` (DQNLoss forward, double-Q target, backward), ``optimizer`` (Adam, fused
where the device supports it, against ``optimizer_loop``, PyTorch's default per-parameter
loop), ``soft_target`` (one SoftUpdate; the agent calls it every ``target_every`` updates)
and ``priorities``. The buffer holds random transitions of the real shapes: the cost of an
update does not depend on what the observations hold.

``--precision bf16`` runs the forward passes under bfloat16 autocast (``agent.precision``),
``--map-dtype uint8`` stores the observation maps as counts (``observation_map.dtype``).

    python benchmarks/train_step.py [--updates 50] [--threads 2] [--batch 32]
    python benchmarks/train_step.py --batch 256 --precision bf16 --map-dtype uint8 --threads 1
"""

from __future__ import annotations

import argparse
import json
import time

import torch
from tensordict import TensorDict
from torchrl.data import Categorical

from vpp.agents import DQNAgent, DQNConfig
from vpp.models import build_qnet

_NETWORK = {  # conf/network/ot.yaml
    "o": {
        "conv_channels": [36, 48],
        "kernel_size": 4,
        "stride": 2,
        "padding": 1,
        "fc": [512, 256, 64],
        "circular_azimuth": True,
    },
    "t": {"fc": [64, 128], "lstm_hidden": 96, "out": 64},
}
_SHAPES = {"observation_map": (20, 18, 36), "pose_history": (5, 6)}


def _ms(fn, repeats: int) -> float:
    fn()  # warm-up
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats * 1e3


def _maps(n: int, device: torch.device, map_dtype: str) -> dict[str, torch.Tensor]:
    if map_dtype == "uint8":  # cell counts, as ObservationMap(dtype="uint8") writes them
        obs_map = torch.randint(0, 40, (n, *_SHAPES["observation_map"]), dtype=torch.uint8, device=device)
    else:
        obs_map = torch.rand(n, *_SHAPES["observation_map"], device=device)
    return {"observation_map": obs_map, "pose_history": torch.rand(n, *_SHAPES["pose_history"], device=device)}


def _random_transitions(n: int, device: torch.device, map_dtype: str = "float32") -> TensorDict:
    obs, nxt = _maps(n, device, map_dtype), _maps(n, device, map_dtype)
    flags = {k: torch.zeros(n, 1, dtype=torch.bool, device=device) for k in ("done", "terminated", "truncated")}
    return TensorDict(
        {**obs, "action": torch.randint(10, (n,), device=device), "next": {**nxt, "reward": torch.rand(n, 1), **flags}},
        batch_size=[n],
        device=device,
    )


def measure(
    device: torch.device, updates: int, batch: int, precision: str = "fp32", map_dtype: str = "float32"
) -> dict:
    net = build_qnet(_NETWORK, _SHAPES, 10, head=[64])
    config = DQNConfig(batch_size=batch, replay_start=batch, precision=precision)
    agent = DQNAgent(net, net.in_keys, Categorical(10, shape=(4,)), config, device=device)
    agent.buffer.extend(_random_transitions(4 * batch + 64, device, map_dtype))
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)

    def timed(fn):
        def run():
            fn()
            sync()

        return _ms(run, updates)

    sample = agent.buffer.sample()

    autocast = torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")

    def loss_backward():
        agent.optimizer.zero_grad(set_to_none=True)
        with autocast:
            loss = agent.loss(sample)["loss"]
        loss.backward()

    loss_backward()
    loop = torch.optim.Adam(agent.loss.parameters(), lr=1e-4, foreach=False)
    with_errors = sample.clone().set("td_error", torch.rand(batch, 1, device=device))
    return {
        "device": device.type,
        "threads": torch.get_num_threads(),
        "batch": batch,
        "precision": precision,
        "map_dtype": map_dtype,
        "params": sum(p.numel() for p in net.parameters()),
        "update_ms": round(timed(agent.update), 2),
        "stages_ms": {
            "sample": round(timed(agent.buffer.sample), 2),
            "loss_backward": round(timed(loss_backward), 2),
            "optimizer": round(timed(agent.optimizer.step), 2),
            "optimizer_loop": round(timed(loop.step), 2),
            "soft_target": round(timed(agent.target_updater.step), 2),
            "priorities": round(timed(lambda: agent.buffer.update_tensordict_priority(with_errors)), 2),
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=50)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--precision", choices=["fp32", "bf16"], default="fp32")
    parser.add_argument("--map-dtype", choices=["float32", "uint8"], default="float32")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    devices = [torch.device("cpu")] + ([torch.device("cuda")] if torch.cuda.is_available() else [])
    for device in devices:
        print(json.dumps(measure(device, args.updates, args.batch, args.precision, args.map_dtype)))


if __name__ == "__main__":
    main()
