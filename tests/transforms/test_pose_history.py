"""PoseHistory pads with zeros after a reset and shifts one frame per step."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import TransformedEnv

from vpp.envs import P3DEnv
from vpp.scene import SceneConfig
from vpp.transforms import PoseHistory

TINY = SceneConfig(world_size=(1.2, 1.2, 0.8), resolution=0.04, num_plants=1, wall_margin=0.1, plant_variants=2)


def _env(batch=2, length=3):
    return TransformedEnv(P3DEnv(num_envs=batch, scene=TINY, seed=4), PoseHistory(length=length))


def test_history_pads_with_zeros_and_shifts():
    torch.manual_seed(0)
    env = _env()
    td = env.rollout(5, break_when_any_done=False)
    history, delta = td["next", "pose_history"], td["next", "pose_delta"]
    assert history.shape == (2, 5, 3, 6)
    assert (td["pose_history"][:, 0] == 0).all()  # the reset: all zero
    for t in range(5):
        torch.testing.assert_close(history[:, t, -1], delta[:, t])  # newest last
        if t >= 1:
            torch.testing.assert_close(history[:, t, :-1], history[:, t - 1, 1:])  # shifted by one
    torch.testing.assert_close(history[:, 0, :-1], torch.zeros(2, 2, 6))  # padding before the first step
    assert delta.abs().sum() > 0


def test_partial_reset_clears_only_that_env():
    torch.manual_seed(0)  # the random actions of rollout()
    env = _env()
    td = env.rollout(4, break_when_any_done=False)
    last = td[:, -1]["next"].clone()
    assert last["pose_history"].abs().sum(dim=(-1, -2)).gt(0).all()
    last["_reset"] = torch.tensor([[True], [False]])
    out = env.reset(last)
    assert (out["pose_history"][0] == 0).all()
    torch.testing.assert_close(out["pose_history"][1], last["pose_history"][1])


def test_length_must_be_positive():
    with pytest.raises(ValueError, match="length"):
        PoseHistory(length=0)
