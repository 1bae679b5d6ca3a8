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

Relative moves alone hide where the camera is: five steps after its last pitch turn the
history no longer tells the pitch, nor ever the height. ``absolute=AbsolutePose(...)``
adds both to every frame, ``(B, N, 8)``, scaled to [-1, 1] (:class:`AbsolutePose`):

>>> absolute = AbsolutePose(pitch_limit=env.base_env.actions.pitch_limit, height=(0.05, 0.95))
>>> env = TransformedEnv(P3DEnv(2, SceneConfig(world_size=(1.5, 1.5, 1.0), resolution=0.05, num_plants=1)),
...                      PoseHistory(length=3, absolute=absolute))
>>> history = env.reset()["pose_history"]
>>> history.shape, bool((history[:, :2] == 0).all())  # padding frames stay zero
(torch.Size([2, 3, 8]), True)
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Composite, Unbounded
from torchrl.envs import CatFrames, Compose, ExcludeTransform, Transform, UnsqueezeTransform

__all__ = ["AbsolutePose", "PoseHistory"]

_FRAME_KEY = "_pose_delta_frame"


@dataclass(frozen=True)
class AbsolutePose:
    """How the camera's absolute pitch and height are scaled into a pose-history frame.

    Both become ``2 (v - low) / (high - low) - 1``, so [-1, 1] over the range the env allows:
    pitch over ``[-pitch_limit, pitch_limit]`` (positive looks down), height over the
    workspace's ``(z_low, z_high)``.

    Attributes:
        pitch_limit: radians, the env's pitch clamp (``ActionSet.pitch_limit``).
        height: ``(low, high)`` metres, the workspace's floor and ceiling for the camera.
    """

    pitch_limit: float
    height: tuple[float, float]

    def __post_init__(self) -> None:
        if not self.pitch_limit > 0:
            raise ValueError(f"AbsolutePose needs pitch_limit > 0, got {self.pitch_limit!r}")
        low, high = self.height
        if not high > low:
            raise ValueError(f"AbsolutePose needs height (low, high) with high > low, got {self.height!r}")

    def features(self, pose: torch.Tensor) -> torch.Tensor:
        """``(*batch, 6)`` poses ``-> (*batch, 2)`` scaled pitch and height."""
        low, high = self.height
        pitch = pose[..., 4] / self.pitch_limit
        height = 2 * (pose[..., 2] - low) / (high - low) - 1
        return torch.stack((pitch, height), dim=-1).to(torch.float32)


class _PoseFrame(Transform):
    """``(*batch, 6 [+ 2])`` frame: ``pose_delta``, then the scaled absolute pitch and height."""

    def __init__(self, absolute: AbsolutePose, in_key: NestedKey, out_key: NestedKey, pose_key: NestedKey) -> None:
        super().__init__(in_keys=[in_key, pose_key], out_keys=[out_key])
        self.absolute = absolute

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        delta, pose = (next_tensordict.get(key) for key in self.in_keys)
        next_tensordict.set(self.out_keys[0], torch.cat((delta, self.absolute.features(pose)), dim=-1))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        delta = observation_spec[self.in_keys[0]]
        observation_spec[self.out_keys[0]] = Unbounded(
            shape=(*delta.shape[:-1], delta.shape[-1] + 2), dtype=torch.float32, device=delta.device
        )
        return observation_spec


class PoseHistory(Compose):
    """The last ``length`` values of ``in_key`` stacked as ``out_key`` ``(B, length, F)``.

    Args:
        length: N, frames kept (the paper uses 5).
        in_key: the per-step pose change written by the env (``F`` = 6).
        out_key: where the history goes.
        absolute: also put the camera's absolute pitch and height (read from ``pose_key``)
            in every frame (``F`` = 8); ``None`` (the paper) keeps the relative moves only.
        pose_key: the env's camera pose, read only with ``absolute``.
    """

    def __init__(
        self,
        length: int = 5,
        in_key: NestedKey = "pose_delta",
        out_key: NestedKey = "pose_history",
        absolute: AbsolutePose | None = None,
        pose_key: NestedKey = "pose",
    ) -> None:
        if length < 1:
            raise ValueError(f"pose history length must be >= 1, got {length!r}")
        frame = [] if absolute is None else [_PoseFrame(absolute, in_key, _FRAME_KEY, pose_key)]
        source = in_key if absolute is None else _FRAME_KEY
        super().__init__(
            *frame,
            UnsqueezeTransform(dim=-2, in_keys=[source], out_keys=[_FRAME_KEY]),
            CatFrames(N=length, dim=-2, in_keys=[_FRAME_KEY], out_keys=[out_key], padding="constant"),
            ExcludeTransform(_FRAME_KEY),
        )
        self.length = length
        self.absolute = absolute
