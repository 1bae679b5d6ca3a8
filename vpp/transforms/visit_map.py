"""The reward's exploration term: a coarse map of the places the camera has been.

The world is cut into blocks of ``block_cells`` cells per side (16 in the paper, so the
default 400 x 400 x 150 world has 25 x 25 x 10 blocks, the last layer partial; the
reference's 9 drops it). Each step marks the ``(2 radius + 1)^3`` blocks around the
block holding the camera (3 x 3 x 3 by default); ``new_visits`` is the number of blocks
this step marked for the first time. The map is reset per environment with the episode.

>>> import torch
>>> from tensordict import TensorDict
>>> from vpp.world import GridGeometry
>>> visits = VisitMap(GridGeometry((0, 0, 0), 0.01, (400, 400, 150)))
>>> td = TensorDict({"pose": torch.tensor([[2.0, 2.0, 0.75, 0, 0, 0]])}, batch_size=[1])
>>> int(visits(td)["new_visits"]), int(visits(td)["new_visits"])  # 27 new blocks, then none
(27, 0)
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from vpp.world.grid import GridGeometry

__all__ = ["VisitMap"]


class VisitMap(Transform):
    """Counts newly visited coverage blocks around the camera, per environment.

    Args:
        geometry: the world grid.
        block_cells: block edge in cells.
        radius: blocks marked on each side of the camera's block.
        pose_key: the camera pose ``(*batch, 6)``; its first three entries are the position.
        out_key: where the count ``(*batch, 1)`` int64 goes.

    Any batch shape works (a batched env of batched envs, ``SerialEnv(N, P3DEnv(B))``, has
    ``(N, B)``): its environments are counted as one flat row each.
    """

    def __init__(
        self,
        geometry: GridGeometry,
        block_cells: int = 16,
        radius: int = 1,
        pose_key: NestedKey = "pose",
        out_key: NestedKey = "new_visits",
    ) -> None:
        if block_cells < 1 or radius < 0:
            raise ValueError(f"VisitMap needs block_cells >= 1 and radius >= 0, got {block_cells}, {radius}")
        super().__init__(in_keys=[pose_key], out_keys=[out_key])
        self.geometry = geometry
        self.block_cells = int(block_cells)
        self.radius = int(radius)
        self.blocks = tuple(math.ceil(n / block_cells) for n in geometry.shape)
        self.visited: torch.Tensor | None = None  # (flat batch, *blocks) bool, made on first use
        span = torch.arange(-radius, radius + 1)
        self._offsets = torch.stack(torch.meshgrid(span, span, span, indexing="ij"), dim=-1).reshape(-1, 3)

    def _state(self, batch: int, device: torch.device) -> torch.Tensor:
        if self.visited is None or self.visited.shape[0] != batch or self.visited.device != device:
            self.visited = torch.zeros(batch, *self.blocks, dtype=torch.bool, device=device)
        return self.visited

    def _mark(self, pose: torch.Tensor) -> torch.Tensor:
        """Marks the blocks around each pose ``(*batch, 6)``; the new ones per env ``(*batch, 1)``."""
        batch = pose.shape[:-1]
        pose = pose.reshape(-1, pose.shape[-1])
        visited = self._state(pose.shape[0], pose.device)
        cells = self.geometry.world_to_cell(pose[:, :3].to(torch.float64))
        block = torch.div(cells, self.block_cells, rounding_mode="floor")
        around = block.unsqueeze(1) + self._offsets.to(block.device)  # (B, K, 3)
        limit = torch.tensor(self.blocks, device=block.device)
        valid = ((around >= 0) & (around < limit)).all(-1)
        env = torch.arange(pose.shape[0], device=pose.device).unsqueeze(1).expand_as(valid)
        env, around = env[valid], around[valid]  # blocks outside the world do not exist
        index = (env, around[:, 0], around[:, 1], around[:, 2])
        new = ~visited[index]
        visited[index] = True
        counts = torch.zeros(pose.shape[0], 1, dtype=torch.int64, device=pose.device)
        counts.index_add_(0, env, new.to(torch.int64).unsqueeze(-1))
        return counts.reshape(*batch, 1)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict.set(self.out_keys[0], self._mark(next_tensordict.get(self.in_keys[0])))
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Called on its own (outside an env): mark the poses of ``tensordict``, one step."""
        return self._call(tensordict)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        pose = tensordict_reset.get(self.in_keys[0])
        visited = self._state(pose[..., 0].numel(), pose.device)
        reset = tensordict.get("_reset", None) if tensordict is not None else None
        if reset is None:
            visited.zero_()
        else:
            visited[reset.reshape(-1).to(visited.device)] = False
        # The start position counts as visited; the reset itself is rewarded with nothing.
        self._mark(pose)
        tensordict_reset.set(self.out_keys[0], torch.zeros(*pose.shape[:-1], 1, dtype=torch.int64, device=pose.device))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec[self.out_keys[0]] = Unbounded(
            shape=(*observation_spec.shape, 1), dtype=torch.int64, device=observation_spec.device
        )
        return observation_spec
