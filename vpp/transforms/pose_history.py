"""The network's second input: the last N pose changes, built on TorchRL's ``CatFrames``.

:class:`PoseHistory` unsqueezes each step's ``pose_delta`` ``(B, 6)`` into a frame
``(B, 1, 6)`` and lets ``CatFrames`` keep the last ``N`` of them as ``pose_history``
``(B, N, 6)``, oldest first, newest last (the order an LSTM reads). After a reset, full or
partial (``"_reset"``), the frames before the first are zeros: the reset's own
``pose_delta`` is zero too, so a fresh episode starts from an all-zero history.

>>> from torchrl.envs import TransformedEnv
>>> from vpp.envs import P3DEnv
>>> from vpp.scene import SceneConfig
>>> env = P3DEnv(2, SceneConfig(world_size=(1.5, 1.5, 1.0), resolution=0.05, num_plants=1))
>>> env = TransformedEnv(env, PoseHistory(length=3))
>>> td = env.rollout(4, break_when_any_done=False)
>>> td["pose_history"].shape  # (B, T, N, 6)
torch.Size([2, 4, 3, 6])
>>> bool((td["pose_history"][:, 0] == 0).all())  # a fresh episode: all zeros
True
"""

from __future__ import annotations

from tensordict.utils import NestedKey
from torchrl.envs import CatFrames, Compose, ExcludeTransform, UnsqueezeTransform

__all__ = ["PoseHistory"]

_FRAME_KEY = "_pose_delta_frame"


class PoseHistory(Compose):
    """The last ``length`` values of ``in_key`` stacked as ``out_key`` ``(B, length, 6)``.

    Args:
        length: N, frames kept (the paper uses 5).
        in_key: the per-step pose change written by the env.
        out_key: where the history goes.
    """

    def __init__(self, length: int = 5, in_key: NestedKey = "pose_delta", out_key: NestedKey = "pose_history") -> None:
        if length < 1:
            raise ValueError(f"pose history length must be >= 1, got {length!r}")
        super().__init__(
            UnsqueezeTransform(dim=-2, in_keys=[in_key], out_keys=[_FRAME_KEY]),
            CatFrames(N=length, dim=-2, in_keys=[_FRAME_KEY], out_keys=[out_key], padding="constant"),
            ExcludeTransform(_FRAME_KEY),
        )
        self.length = length
