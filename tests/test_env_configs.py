"""The Hydra groups env/, env/actions/, reward/ build the same env as make_env's arguments."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_module

import vpp
from vpp.make import PAPER_REWARD

#: conf/scene/small.yaml, spelled out.
SMALL_SCENE = {"world_size": [1.6, 1.6, 1.0], "resolution": 0.04, "num_plants": 2, "min_spacing": 0.1}
SMALL_SCENE |= {"wall_margin": 0.05, "plant_variants": 2}


def _cfg(*overrides: str, reward: str = "paper"):
    with initialize_config_module("vpp.conf", version_base="1.3"):
        return compose("demo", overrides=["+env=p3d", f"+reward={reward}", "scene=small", "env.num_envs=2", *overrides])


def _env(cfg):
    return vpp.make_env(**cfg.env, scene=cfg.scene, sensor=cfg.sensor, reward=cfg.reward, seed=cfg.seed)


def test_config_env_equals_the_plain_call():
    cfg = _cfg()
    from_config = _env(cfg)
    plain = vpp.make_env(
        num_envs=2,
        seed=cfg.seed,
        scene=SMALL_SCENE,
    )
    assert from_config.observation_spec == plain.observation_spec
    a, b = from_config.reset(), plain.reset()
    for key in ("pose", "observation_map", "pose_history"):
        torch.testing.assert_close(a[key], b[key])
    reward = next(t for t in from_config.transform if type(t).__name__ == "ExplorationReward")
    assert reward.weights == PAPER_REWARD["terms"]


@pytest.mark.parametrize(
    ("name", "expected"),
    [("roi_only", {"roi": 200.0}), ("coverage", {"roi": 1.0, "occupied": 1.0, "free": 0.02, "collision": -10.0})],
)
def test_reward_variants(name, expected):
    env = _env(_cfg(reward=name))
    reward = next(t for t in env.transform if type(t).__name__ == "ExplorationReward")
    assert expected.items() <= reward.weights.items()


def test_action_variants():
    text = _env(_cfg("env/actions=paper_text")).base_env.actions
    assert text.move_step == pytest.approx(0.02) and text.turn_step == pytest.approx(torch.pi / 9)
    roll = _env(_cfg("env/actions=with_roll")).base_env.actions
    assert len(roll) == 12
    assert _env(_cfg("env.max_steps=7")).transform[-3].max_steps == 7
