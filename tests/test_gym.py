"""The gymnasium adapter passes gymnasium's own checker and mirrors the TorchRL env."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vpp  # noqa: F401 (registers vpp/P3D-v0)
from vpp.gym import P3DGymEnv

TINY = {"world_size": [1.2, 1.2, 0.8], "resolution": 0.04, "num_plants": 1, "wall_margin": 0.1, "plant_variants": 2}


def test_registered_env_passes_the_gymnasium_checker():
    env = gymnasium.make("vpp/P3D-v0", scene=TINY, max_steps=20)
    check_env(env.unwrapped, skip_render_check=True)


def test_episode_runs_to_truncation_with_coverage_in_info():
    env = gymnasium.make("vpp/P3D-v0", scene=TINY, max_steps=4)
    obs, info = env.reset(seed=1)
    assert obs["observation_map"].shape == (20, 18, 36) and obs["observation_map"].dtype == np.float32
    assert obs["pose_history"].shape == (5, 6) and not obs["pose_history"].any()
    for t in range(4):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(reward, float) and not terminated
        assert truncated == (t == 3)
        assert 0.0 <= info["coverage_roi_observable"] <= 1.0
    assert obs in env.observation_space


def test_same_seed_same_episode_and_bad_input():
    env = P3DGymEnv(scene=TINY)
    a, _ = env.reset(seed=3)
    step_a = env.step(2)[0]
    b, _ = env.reset(seed=3)
    step_b = env.step(2)[0]
    np.testing.assert_array_equal(a["observation_map"], b["observation_map"])
    np.testing.assert_array_equal(step_a["pose_history"], step_b["pose_history"])
    with pytest.raises(ValueError, match="outside"):
        env.step(10)
    with pytest.raises(ValueError, match="num_envs"):
        P3DGymEnv(num_envs=2)


def test_action_masks_name_the_moves_the_env_would_refuse():
    env = P3DGymEnv(scene=TINY)
    with pytest.raises(RuntimeError, match="reset"):
        env.action_masks()
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["action_mask"], env.action_masks())
    # walk forward until the wall: the last refused step is the one the mask had ruled out
    for _ in range(20):
        allowed = env.action_masks().copy()
        _, _, _, _, info = env.step(0)
        assert info["collision"] == (not allowed[0])
        if info["collision"]:
            break
    assert info["collision"] and not env.action_masks()[0] and env.action_masks()[8]
