"""The training loop: a TorchRL ``Collector`` on the batched env feeding a :class:`DQNAgent`.

Each collector batch is one step of every environment (``frames_per_batch = B``). The
transitions go to the replay buffer (only the network's inputs, the action and what the
loss needs: never the belief), then ``updates_per_frame * B`` gradient steps follow once
the buffer holds ``replay_start`` transitions. Metrics go to a TorchRL logger; a
checkpoint (:mod:`vpp.agents.checkpoint`) is written atomically every
``checkpoint_every`` frames and at the end, and :func:`train` with ``resume=True``
continues from the last one (the frame count, networks, optimiser, schedules and RNG
states; episodes in flight when the run stopped start afresh).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import EnvBase
from tqdm.auto import tqdm

from vpp.agents.checkpoint import checkpoint_info, load_checkpoint, save_checkpoint
from vpp.agents.dqn import DQNAgent

__all__ = ["TrainConfig", "train", "transition_keys"]


@dataclass
class TrainConfig:
    """How long to train and how often to log and save.

    Attributes:
        total_frames: environment-steps to collect (over all environments).
        checkpoint_every: frames between checkpoints.
        log_every: frames between logged metrics.
        save_buffer: also store the replay buffer in the checkpoint (large).
        progress: show a tqdm bar.
    """

    total_frames: int = 20_000
    checkpoint_every: int = 5_000
    log_every: int = 500
    save_buffer: bool = False
    progress: bool = True

    def __post_init__(self) -> None:
        if self.total_frames < 1 or self.checkpoint_every < 1 or self.log_every < 1:
            raise ValueError(f"train config: total_frames, checkpoint_every, log_every must be >= 1, got {self!r}")


def transition_keys(in_keys: list[str]) -> list:
    """What the replay buffer keeps of a transition: the inputs, before and after."""
    nxt = [("next", k) for k in in_keys] + [("next", k) for k in ("reward", "done", "terminated", "truncated")]
    return [*in_keys, "action", *nxt]


def train(
    env: EnvBase,
    agent: DQNAgent,
    in_keys: list[str],
    config: TrainConfig,
    out_dir: str | Path,
    logger=None,
    resume: bool = False,
    on_batch: Callable[[int], None] | None = None,
) -> dict:
    """Train ``agent`` on ``env``; returns the last metrics (frames, episodes, coverage).

    Args:
        env: the transformed, batched env (``vpp.make_env``).
        agent: the learner.
        in_keys: observation keys of the network.
        config: budget and cadence.
        out_dir: the run directory; checkpoints go to ``out_dir/checkpoints/``.
        logger (torchrl.record.loggers.Logger | None): a TorchRL logger
            (``log_scalar(name, value, step)``), or ``None``.
        resume: continue from ``out_dir/checkpoints/last.pt`` if it exists.
        on_batch: called with the frame count after each batch (tests, callbacks).
    """
    out_dir = Path(out_dir)
    ckpt_path = out_dir / "checkpoints" / "last.pt"
    frames, wall_before = 0, 0.0
    if resume and ckpt_path.exists():
        frames = load_checkpoint(ckpt_path, agent)
        wall_before = checkpoint_info(ckpt_path)["wall_s"]
        env.set_seed(int(torch.randint(2**31 - 1, (1,))))  # new episodes, drawn from the restored RNG
    remaining = config.total_frames - frames
    summary = {"frames": frames, "resumed_from": frames if resume else 0}
    if remaining <= 0:
        summary["wall_s"] = wall_before
        return summary
    B = int(env.batch_size[0]) if env.batch_size else 1
    keep = transition_keys(list(dict.fromkeys([*in_keys, *agent.observation_keys])))
    collector = Collector(env, agent.policy, frames_per_batch=B, total_frames=remaining)
    bar = tqdm(total=config.total_frames, initial=frames, disable=not config.progress, unit="frame")
    recent_cov: list[float] = []
    next_log = frames + config.log_every
    next_ckpt = frames + config.checkpoint_every
    start, start_frames = time.perf_counter(), frames
    metrics: dict[str, float] = {}

    def wall() -> float:  # training wall time over every part of a resumed run
        return wall_before + time.perf_counter() - start

    try:
        for data in collector:
            agent.store(data, keep)
            flat = data.reshape(-1)
            frames += flat.numel()
            done = flat["next", "done"].reshape(-1)
            finished = int(done.sum())
            agent.anneal(flat.numel(), finished)
            if agent.ready():
                for _ in range(max(1, round(agent.config.updates_per_frame * flat.numel()))):
                    metrics = agent.update()
            if finished:
                ended = flat["next"][done]
                recent_cov = (recent_cov + ended["coverage", "roi_observable"].reshape(-1).tolist())[-20:]
                _log_episodes(logger, ended, frames)
            bar.update(flat.numel())
            fps = (frames - start_frames) / max(1e-9, time.perf_counter() - start)
            if recent_cov:
                bar.set_postfix(fps=f"{fps:.0f}", roi_cov=f"{sum(recent_cov) / len(recent_cov):.2f}")
            if frames >= next_log:
                next_log += config.log_every
                _log(
                    logger,
                    frames,
                    {**metrics, "epsilon": agent.epsilon, "beta": agent.beta, "lr": agent.lr, "fps": fps},
                )
            if frames >= next_ckpt:
                next_ckpt += config.checkpoint_every
                save_checkpoint(ckpt_path, agent, frames, save_buffer=config.save_buffer, wall_s=wall())
            if on_batch is not None:
                on_batch(frames)
    finally:
        bar.close()
        collector.shutdown()
    save_checkpoint(ckpt_path, agent, frames, save_buffer=config.save_buffer, wall_s=wall())
    fps = (frames - start_frames) / max(1e-9, time.perf_counter() - start)
    summary.update(frames=frames, episodes=agent.episodes, wall_s=wall(), fps=fps, **metrics)
    if recent_cov:
        summary["recent_roi_coverage"] = sum(recent_cov) / len(recent_cov)
    return summary


def _log(logger, step: int, values: dict[str, float]) -> None:
    if logger is None:
        return
    for name, value in values.items():
        logger.log_scalar(name, float(value), step=step)


def _log_episodes(logger, ended: TensorDictBase, frames: int) -> None:
    _log(
        logger,
        frames,
        {
            "episode_return": float(ended["episode_reward"].mean()),
            "episode_roi_coverage": float(ended["coverage", "roi_observable"].mean()),
            "episode_occupied_coverage": float(ended["coverage", "occupied_observable"].mean()),
        },
    )
