"""``vpp-train``: Double DQN with prioritized replay on the P3D env, composed by Hydra.

Trains (``conf/train.yaml``: env, scene, sensor, reward, network, agent, logger and an
optional ``experiment`` preset), then runs the greedy policy and a random one on the same
evaluation scenes and start poses, prints their coverage side by side and writes, in the
run directory: the resolved config (Hydra's ``.hydra/``), the logger's metrics
(``train/scalars/*.csv`` by default), ``checkpoints/last.pt``, ``coverage.png`` and
``summary.json``.

    vpp-train                                  # the default short run
    vpp-train experiment=smoke                 # seconds, tiny world
    vpp-train experiment=paper device=cuda     # the paper's budget
    vpp-train -m reward=paper,roi_only network=ot,o seed=0,1   # a sweep
    vpp-train hydra.run.dir=outputs/run1 resume=true           # continue a killed run
    vpp-train scene=paper_task sensor=paper_task env.pose_absolute=true init_from=pretrained  # fine-tune vpp's own
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from torchrl.record.loggers import get_logger

from vpp.agents import DQNAgent, DQNConfig, with_epsilon
from vpp.agents.baselines import make_policy
from vpp.agents.checkpoint import init_networks
from vpp.agents.trainer import TrainConfig, train
from vpp.envs import COVERAGE_KEYS, KEYS
from vpp.evaluation.runner import run_episodes
from vpp.make import env_for_worker, env_from_config, qnet_from_config
from vpp.pretrained import network_weights
from vpp.viz import plot_coverage_curves

EVAL_EPSILON = 0.15


def _dataclass(cls, fields, group: str):
    """Build a config dataclass from a group, naming the key on an unknown one."""
    values = OmegaConf.to_container(fields, resolve=True)
    known = set(cls.__dataclass_fields__)
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"config {group}: unknown key(s) {unknown}; known: {sorted(known)}")
    return cls(**values)


def validate(cfg: DictConfig) -> None:
    """Checks across groups that no single group can make, each naming its keys."""
    if cfg.env.get("type", "p3d") == "arm":  # the arm env's steps and camera are its own (env.arm)
        move, camera_range = float(cfg.env.arm.move_step), float(cfg.env.arm.max_range)
        keys = ("env.arm.max_range", "env.arm.move_step")
    else:
        move, camera_range = float(cfg.env.actions.move_step), float(cfg.sensor.camera.max_range)
        keys = ("sensor.camera.max_range", "env.actions.move_step")
    if camera_range <= move:
        raise ValueError(f"{keys[0]} ({camera_range} m) must exceed {keys[1]} ({move} m)")
    if cfg.env.get("type", "p3d") == "arm" and cfg.agent.get("action_mask") and not cfg.env.arm.action_mask:
        raise ValueError(
            "agent.action_mask=true needs the arm env's action_mask: set env.arm.action_mask=true (the exact mask, "
            "about 5 ms per action per step) or agent.action_mask=false"
        )
    if int(cfg.env.num_envs) < 1:
        raise ValueError(f"env.num_envs must be >= 1, got {cfg.env.num_envs}")
    if int(cfg.eval.episodes) < 1 or int(cfg.eval.steps) < 1:
        raise ValueError(f"eval.episodes and eval.steps must be >= 1, got {cfg.eval.episodes}, {cfg.eval.steps}")


def _logger(cfg: DictConfig, out_dir: Path):
    options = {k: v for k, v in OmegaConf.to_container(cfg.logger, resolve=True).items() if k != "type"}
    if cfg.logger.type == "wandb":  # TorchRL passes W&B's own options through wandb_kwargs
        options = {"wandb_kwargs": options}
    return get_logger(cfg.logger.type, logger_name=str(out_dir), experiment_name="train", **options)


def run(cfg: DictConfig, out_dir: Path) -> dict:
    """Train and evaluate as ``cfg`` says, writing into ``out_dir``; returns the summary."""
    validate(cfg)
    agent_config = _dataclass(DQNConfig, cfg.agent, "agent")
    train_config = _dataclass(TrainConfig, cfg.train, "train")
    torch.manual_seed(int(cfg.seed))
    env = env_from_config(cfg, seed=int(cfg.seed))
    qnet = qnet_from_config(cfg.network, env)
    agent = DQNAgent(qnet, qnet.in_keys, env.action_spec, agent_config, device=cfg.device)
    resuming = bool(cfg.resume) and (out_dir / "checkpoints" / "last.pt").exists()
    if cfg.get("init_from") and not resuming:  # a resumed fine-tune continues from its own checkpoint
        init_networks(agent, network_weights(str(cfg.init_from), env), cfg.init_from)
    logger = _logger(cfg, out_dir)
    validation = cfg.validation
    summary = train(
        env,
        agent,
        list(qnet.in_keys),
        train_config,
        out_dir,
        logger=logger,
        resume=bool(cfg.resume),
        env_factory=functools.partial(env_for_worker, OmegaConf.to_container(cfg, resolve=True)),
        seed=int(cfg.seed),
        validate=functools.partial(_validation_score, cfg, agent, validation),
    )
    env.close()

    # Greedy policy and random policy on the same evaluation scenes and start poses.
    episodes, steps, seed = int(cfg.eval.episodes), int(cfg.eval.steps), int(cfg.eval.seed)

    policies = {
        "learned (greedy)": lambda env: agent.actor,
        f"learned (eps {EVAL_EPSILON})": lambda env: with_epsilon(agent, EVAL_EPSILON),
        "random": lambda env: make_policy("random", env, seed=seed),
    }
    curves = {}
    for name, make_policy_for in policies.items():
        eval_env = env_from_config(cfg, num_envs=episodes, max_steps=steps, seed=seed, scene_pool=None)
        records = run_episodes(eval_env, make_policy_for(eval_env), steps)
        curves[name] = {key: records[key] for key in COVERAGE_KEYS}
    final = {
        name: {key: float(value[:, -1].mean()) for key, value in by_key.items()} for name, by_key in curves.items()
    }
    plot_coverage_curves(curves, out_dir / "coverage.png", title=f"{episodes} episodes of {steps} steps")
    summary["evaluation"] = {"episodes": episodes, "steps": steps, "seed": seed, "final_coverage": final}
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"after {summary['frames']} training frames, {episodes} evaluation episodes of {steps} steps:")
    print(f"{'policy':<20} {'ROI (observable)':>17} {'occupied (observable)':>22}")
    for name, values in final.items():
        print(f"{name:<20} {values[KEYS.roi_observable]:>17.3f} {values[KEYS.occupied_observable]:>22.3f}")
    print(f"results in {out_dir}")
    return summary


def _validation_score(cfg: DictConfig, agent: DQNAgent, validation: DictConfig) -> float:
    """The agent's greedy policy's mean ROI coverage of observable cells after
    ``validation.steps`` steps, on ``validation.episodes`` episodes drawn from
    ``validation.seed`` (a fresh env: the same every time), with the backtrack mask where
    ``validation.backtrack_mask`` says so."""
    steps, overrides = int(validation.steps), {}
    if validation.get("backtrack_mask") is not None:
        overrides["backtrack_mask"] = bool(validation.backtrack_mask)
    env = env_from_config(
        cfg, num_envs=int(validation.episodes), max_steps=steps, seed=int(validation.seed), scene_pool=None, **overrides
    )
    try:
        return float(run_episodes(env, agent.actor, steps)[KEYS.roi_observable][:, -1].mean())
    finally:
        env.close()


@hydra.main(version_base="1.3", config_path="pkg://vpp.conf", config_name="train")
def main(cfg: DictConfig) -> float:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    summary = run(cfg, out_dir)
    return summary["evaluation"]["final_coverage"]["learned (greedy)"][KEYS.roi_observable]


if __name__ == "__main__":
    main()
