"""A reward term of one's own: a cost for turning the camera.

A term is a function of the step's output tensordict that returns one value per
environment, shape ``(B, 1)``. ``pose_delta`` holds each step's pose change
``[dx, dy, dz, dyaw, dpitch, droll]`` in units of the action steps (a 15-degree turn is 1;
zero for a refused move), so the turn is the sum of the absolute angle changes, in turn
steps. Give it a negative weight to make turns cost.
"""

import torch
from tensordict import TensorDictBase


def turning(td: TensorDictBase) -> torch.Tensor:
    """Turn steps turned this step, ``(B, 1)``."""
    return td.get("pose_delta")[..., 3:].abs().sum(-1, keepdim=True)
