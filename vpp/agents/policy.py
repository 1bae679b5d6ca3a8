"""The common part of the learning-free policies: a TensorDict module bound to one P3D env.

A policy reads what it needs from the env it was made for (poses, the workspace, the
belief; never the ground truth) and writes ``action`` into the tensordict it is given, so
it plugs into ``env.rollout`` and the evaluation runner like TorchRL's own actors.
"""

from __future__ import annotations

from typing import ClassVar

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase

from vpp.envs.p3d import P3DEnv

__all__ = ["EnvPolicy", "p3d_base"]


def p3d_base(env: EnvBase, any_env: bool = False) -> P3DEnv:
    """The :class:`P3DEnv` under ``env`` (a ``TransformedEnv`` or the env itself).

    With ``any_env``, any env with an ``actions`` set is accepted (policies that need
    nothing else, such as ``random``, also act in the arm env).
    """
    base = getattr(env, "base_env", env)
    if not isinstance(base, P3DEnv) and not (any_env and hasattr(base, "actions")):
        raise ValueError(f"this baseline policy needs a P3D env, got {type(base).__name__}")
    return base


class EnvPolicy(TensorDictModuleBase):
    """Base class: the env it acts in, the action count and a seeded random stream.

    Subclasses implement :meth:`act`, returning ``(B,)`` action ids.
    """

    in_keys: ClassVar[list] = []
    out_keys: ClassVar[list] = ["action"]
    any_env: ClassVar[bool] = False  # True: needs only the env's action set

    def __init__(self, env: EnvBase, seed: int = 0) -> None:
        super().__init__()
        self.env = p3d_base(env, self.any_env)
        self.num_actions = len(self.env.actions)
        self.generator = torch.Generator().manual_seed(int(seed))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self.act(tensordict).to(self.env.device)
        tensordict.set("action", action.reshape(tensordict.batch_size))
        return tensordict

    def act(self, tensordict: TensorDictBase) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def started(self, tensordict: TensorDictBase) -> list[int]:
        """The environments whose episode starts with this tensordict (``is_init``)."""
        first = tensordict.get("is_init", None)
        if first is None:
            return []
        return torch.nonzero(first.reshape(-1)).reshape(-1).tolist()
