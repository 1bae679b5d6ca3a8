"""Expected information gain of camera poses, cast through the current belief.

Shared by the one-step ``greedy_gain`` baseline (scoring the poses of the next actions)
and the ``rvp`` sampling planner (scoring sampled views). The camera's rays are
subsampled to ``rays`` x ``rays * 3 / 4`` and sampled every cell up to ``max_range``; a
ray counts the unknown cells before the first cell the belief holds solid, and unknown
cells next to a known ROI cell count ``roi_weight`` times. Only the belief is read, never
the ground truth.

>>> import torch, vpp
>>> tiny = {"world_size": [1.2, 1.2, 0.8], "resolution": 0.04, "num_plants": 1, "wall_margin": 0.1}
>>> env = vpp.make_env(num_envs=1, scene=tiny | {"plant_variants": 2})
>>> _ = env.reset()
>>> gain = ViewGain(env.base_env)
>>> gain(env.base_env.pose, torch.tensor([0])).shape
torch.Size([1])
"""

from __future__ import annotations

from collections.abc import Iterator

import torch

from vpp.envs.base import ViewPlanningEnv
from vpp.sensor.camera import PinholeCamera, rotation_from_ypr, world_rays
from vpp.world.belief import BeliefMap
from vpp.world.grid import GridGeometry
from vpp.world.labels import Label

__all__ = ["ViewGain", "has_face_neighbour"]


class ViewGain:
    """Scores camera poses by the unknown cells their (subsampled) rays would reach.

    Args:
        env: the env (a :class:`~vpp.envs.ViewPlanningEnv`) whose belief, grid and camera are used.
        rays: rays across the image (``rays * 3 // 4`` down).
        roi_weight: weight of an unknown cell with a face neighbour believed ROI.
        max_range: how far a ray is followed (default: the camera's range).
        chunk: poses cast at once (bounds the memory: ``chunk * rays^2 * range / cell``).
    """

    def __init__(
        self,
        env: ViewPlanningEnv,
        rays: int = 16,
        roi_weight: float = 4.0,
        max_range: float | None = None,
        chunk: int = 64,
    ) -> None:
        cam = env.pinhole
        self.env = env
        self.camera = PinholeCamera(
            h_fov_deg=cam.h_fov_deg,
            v_fov_deg=cam.v_fov_deg,
            width=rays,
            height=max(1, rays * 3 // 4),
            max_range=cam.max_range,
        )
        self.roi_weight = float(roi_weight)
        self.chunk = int(chunk)
        reach = cam.max_range if max_range is None else min(float(max_range), cam.max_range)
        res = env.geometry.resolution
        self.samples = torch.arange(0.5, reach / res, 1.0, dtype=torch.float64).mul(res).float()

    def __call__(self, poses: torch.Tensor, env_of: torch.Tensor) -> torch.Tensor:
        """Gains ``(K,)`` of poses ``(K, 6)``, each judged in the belief of env ``env_of[k]``."""
        step = self.chunk
        near_roi = self._cells_next_to_roi()
        out = [self._score(poses[i : i + step], env_of[i : i + step], near_roi) for i in range(0, len(poses), step)]
        return torch.cat(out) if out else torch.zeros(0, dtype=torch.float32, device=poses.device)

    def _cells_next_to_roi(self) -> torch.Tensor:
        """Sorted keys ``env * num_cells + flat`` of the cells with a face neighbour believed ROI.

        Built once per call from the found ROI cells (a few thousand at most), so that
        each ray sample needs one membership test instead of six neighbour reads.
        """
        geo = self.env.geometry
        roi = self.env.found_cells("roi")
        env, column = torch.nonzero(roi >= 0, as_tuple=True)
        cells = geo.unflat_index(roi[env, column])
        keys = [env[inside] * geo.num_cells + flat[inside] for inside, flat in face_neighbours(geo, cells)]
        return torch.unique(torch.cat(keys))

    def _score(self, poses: torch.Tensor, env_of: torch.Tensor, near_roi_keys: torch.Tensor) -> torch.Tensor:
        geo, belief = self.env.geometry, self.env.belief
        dirs = world_rays(self.camera, rotation_from_ypr(poses[:, 3:6]))  # (K, R, 3)
        # float32 samples: half the memory traffic of float64; a cell boundary is all it can move
        poses, dirs = poses.float(), dirs.float()
        points = poses[:, None, None, :3] + dirs[:, :, None] * self.samples.to(poses.device)[None, None, :, None]
        cells = geo.world_to_cell(points)
        inside = geo.contains_cell(cells)
        flat = torch.where(inside, geo.flat_index(cells.clamp(min=0)), torch.full_like(inside, -1, dtype=torch.long))
        owner = env_of.to(flat.device)[:, None, None].expand_as(flat)
        labels = belief.labels_of(owner, flat)
        solid = labels >= Label.OCCUPIED
        before = torch.cumsum(solid.long(), dim=-1) == 0  # up to the first known solid cell
        unknown = (labels == Label.UNKNOWN) & inside & before
        near_roi = torch.zeros_like(unknown)
        if near_roi_keys.numel():
            counted = owner[unknown] * geo.num_cells + flat[unknown]
            keys = near_roi_keys.to(counted.device)  # sorted: a binary search per sample
            at = torch.searchsorted(keys, counted).clamp(max=keys.numel() - 1)
            near_roi[unknown] = keys[at] == counted
        return (unknown.float() + (self.roi_weight - 1.0) * near_roi.float()).sum(dim=(-1, -2))


def has_face_neighbour(belief: BeliefMap, env: torch.Tensor, cells: torch.Tensor, label: Label) -> torch.Tensor:
    """Which cells ``(K, 3)`` (of envs ``env`` ``(K,)``) have a face neighbour the belief labels ``label``.

    Neighbours outside the grid do not count.
    """
    found = torch.zeros(cells.shape[0], dtype=torch.bool, device=cells.device)
    for inside, flat in face_neighbours(belief.geometry, cells):
        found |= inside & (belief.labels_of(env, flat) == label)
    return found


def face_neighbours(geometry: GridGeometry, cells: torch.Tensor) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
    """For each of the six face directions: ``(inside, flat)`` of the neighbours of cells
    ``(K, 3)``; ``flat`` is -1 where the neighbour lies outside the grid."""
    for axis in range(3):
        for step in (-1, 1):
            shifted = cells.clone()
            shifted[:, axis] += step
            inside = geometry.contains_cell(shifted)
            yield inside, torch.where(inside, geometry.flat_index(shifted.clamp(min=0)), -1)
