"""A gymnasium adapter: one P3D environment for RL libraries outside TorchRL.

``import vpp`` registers it as ``"vpp/P3D-v0"``; keyword arguments of
:func:`gymnasium.make` go to :func:`vpp.make_env` (``num_envs`` is always 1):

>>> import gymnasium
>>> import vpp
>>> small = {"world_size": [1.5, 1.5, 1.0], "resolution": 0.05, "num_plants": 1, "wall_margin": 0.1}
>>> env = gymnasium.make("vpp/P3D-v0", scene=small)
>>> obs, info = env.reset(seed=0)
>>> obs["observation_map"].shape, obs["pose_history"].shape
((20, 18, 36), (5, 6))
>>> obs, reward, terminated, truncated, info = env.step(0)
>>> sorted(info)[:3]
['action_mask', 'collision', 'coverage_occupied']

Observations are the two network inputs as numpy arrays: ``observation_map``
``(4 D, H, W)`` shares in [0, 1] and ``pose_history`` ``(N, 6)``. ``info`` holds the
step's coverage (``coverage_roi``, ``coverage_roi_observable``, ...), the new-cell counts,
``collision`` and ``action_mask`` (which actions would change the pose; also
:meth:`P3DGymEnv.action_masks`, the method sb3-contrib's ``MaskablePPO`` calls).
Episodes end with ``terminated`` (every observable ROI cell found) or ``truncated``
(``max_steps``, 300 by default), as in the TorchRL env.

TorchRL's own ``EnvBase.register_gym`` wraps unbatched envs and passes every output key
as an observation (batch dimension included), which gymnasium's checker rejects for this
always-batched env; this adapter is the small, explicit alternative.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from tensordict import TensorDict
from torchrl.envs.utils import step_mdp

from vpp.envs.keys import KEYS
from vpp.transforms.observation_map import shares_from_counts

__all__ = ["ENV_ID", "P3DGymEnv"]

ENV_ID = "vpp/P3D-v0"
_INFO_KEYS = (*KEYS.new_counts, KEYS.collision)


class P3DGymEnv(gymnasium.Env):
    """One P3D environment behind gymnasium's ``reset``/``step`` API.

    Args:
        **make_env_kwargs: :func:`vpp.make_env` arguments except ``num_envs``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, **make_env_kwargs: Any) -> None:
        from vpp.make import make_env  # the top-level factory (above every layer)

        if "num_envs" in make_env_kwargs:
            raise ValueError("P3DGymEnv is a single environment: do not pass num_envs")
        self._env = make_env(num_envs=1, **make_env_kwargs)
        spec = self._env.observation_spec
        obs_map, history = spec["observation_map"].shape[1:], spec["pose_history"].shape[1:]
        self.observation_space = spaces.Dict(
            {
                "observation_map": spaces.Box(0.0, 1.0, shape=tuple(obs_map), dtype=np.float32),
                # One action changes each entry by at most one step unit (see ActionSet.pose_delta).
                "pose_history": spaces.Box(-2.0, 2.0, shape=tuple(history), dtype=np.float32),
            }
        )
        self.action_space = spaces.Discrete(int(self._env.action_spec.n))
        self._td: TensorDict | None = None

    @property
    def torchrl_env(self):
        """The underlying TorchRL env (``batch_size=[1]``)."""
        return self._env

    @staticmethod
    def _observation(td) -> dict[str, np.ndarray]:
        obs_map = td["observation_map"][0]
        if not obs_map.is_floating_point():  # an env with uint8 counts (observation_map.dtype)
            obs_map = shares_from_counts(obs_map)
        return {
            "observation_map": obs_map.cpu().numpy(),
            "pose_history": td["pose_history"][0].cpu().numpy(),
        }

    @staticmethod
    def _info(td) -> dict[str, Any]:
        info: dict[str, Any] = {f"coverage_{k}": float(v[0]) for k, v in td["coverage"].items()}
        info.update({k: td[k][0].item() for k in _INFO_KEYS})
        info["action_mask"] = td["action_mask"][0].cpu().numpy()
        return info

    def action_masks(self) -> np.ndarray:
        """``(A,)`` bool: the actions that would change the pose from the current state."""
        if self._td is None:
            raise RuntimeError("call reset() before action_masks()")
        return self._td["action_mask"][0].cpu().numpy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.set_seed(int(seed))
        self._td = self._env.reset()
        return self._observation(self._td), self._info(self._td)

    def step(self, action):
        if self._td is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(int(action)):
            raise ValueError(f"action {action!r} is outside {self.action_space}")
        td = self._td.clone()
        td["action"] = torch.tensor([int(action)], device=self._env.device)
        out = self._env.step(td)
        nxt = out["next"]
        self._td = step_mdp(out)
        return (
            self._observation(nxt),
            float(nxt["reward"][0]),
            bool(nxt["terminated"][0]),
            bool(nxt["truncated"][0]),
            self._info(nxt),
        )
