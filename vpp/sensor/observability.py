"""Which plant cells a camera could see at all: the denominators of "coverage of observable cells".

A solid (occupied or ROI) cell is *observable* when the straight line from at least one
viewpoint of the workspace to the cell's centre reaches it before any other solid cell,
within the camera's range. Viewpoints are a regular lattice over the free workspace
(outside every plant's collision box), so occlusion by the plant itself (fruit interiors,
fruits behind leaves) and by the other plants is taken into account; viewing direction is
free (the camera can turn to any cell). Lines go to cell centres, so a cell visible only
at a sliver of its corner may be missed: observability is slightly conservative.

The reference instead used hard-coded per-plant ratios computed in isolation; this is
computed for the actual scene and cached per scene seed. It lives in the sensor layer
(not in :mod:`vpp.scene`) because it casts rays with the camera's kernel.

>>> from vpp.scene import SceneConfig, make_scene
>>> scene = make_scene(SceneConfig(world_size=(1.5, 1.5, 1.0), resolution=0.05, num_plants=1), seed=0)
>>> mask = observable_cells(scene, ObservabilityConfig(spacing=0.5))
>>> bool(mask.any()), bool((mask & (scene.ground_truth.labels < 2)).any())
(True, False)
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import torch

from vpp.scene.layout import Scene
from vpp.sensor.kernels import cast_rays, pack_labels
from vpp.world.grid import GridGeometry
from vpp.world.labels import Label

_NUDGE = 1e-6  # cells: bins a ray's stopping point into the cell it entered


@dataclass(frozen=True)
class ObservabilityConfig:
    """How densely to look.

    Attributes:
        spacing: lattice step of the viewpoints, metres.
        margin: distance of the outermost viewpoints from the world's walls and ceiling.
        min_height: lowest viewpoint height, metres.
        max_range: the camera's range, metres.
        chunk: viewpoints cast together (bounds memory: ``chunk * solid cells`` rays).
    """

    spacing: float = 0.4
    margin: float = 0.1
    min_height: float = 0.1
    max_range: float = 3.0
    chunk: int = 16

    def __post_init__(self) -> None:
        if not self.spacing > 0 or not self.max_range > 0 or self.chunk < 1:
            raise ValueError(f"ObservabilityConfig needs spacing > 0, max_range > 0 and chunk >= 1, got {self!r}")


def viewpoints(geometry: GridGeometry, boxes: torch.Tensor, config: ObservabilityConfig) -> torch.Tensor:
    """Lattice viewpoints ``(V, 3)`` inside the world, outside every box ``(P, 2, 3)``."""
    lower = torch.tensor(geometry.origin, dtype=torch.float64)
    upper = torch.tensor(geometry.upper, dtype=torch.float64)
    lo = lower + config.margin
    lo[2] = max(float(lo[2]), float(lower[2]) + config.min_height)
    hi = upper - config.margin
    axes = []
    for a in range(3):
        n = max(1, int(torch.floor((hi[a] - lo[a]) / config.spacing)) + 1)
        span = (n - 1) * config.spacing
        start = (lo[a] + hi[a] - span) / 2  # centre the lattice in the allowed range
        axes.append(start + config.spacing * torch.arange(n, dtype=torch.float64))
    points = torch.stack(torch.meshgrid(*axes, indexing="ij"), dim=-1).reshape(-1, 3)
    if boxes.numel():
        inside = ((points[:, None] >= boxes[None, :, 0]) & (points[:, None] <= boxes[None, :, 1])).all(-1).any(-1)
        points = points[~inside]
    return points


def observable_mask(
    labels: torch.Tensor,
    geometry: GridGeometry,
    points: torch.Tensor,
    max_range: float = 3.0,
    chunk: int = 16,
    regions: torch.Tensor | None = None,
) -> torch.Tensor:
    """Boolean ``(X, Y, Z)``: solid cells of ``labels`` seen first along a line from some point.

    Only solid cells with a free face neighbour are tried (a cell enclosed by solid cells
    cannot be the first one a line meets). ``regions`` ``(P, 2, 3)``, boxes known to hold
    every solid cell (the plants' boxes), lets each line skip the empty space before the
    first box it enters: same answer, a fraction of the work.
    """
    device = labels.device
    solid = labels >= Label.OCCUPIED
    candidates = torch.nonzero(solid & _has_free_neighbour(solid))
    mask = torch.zeros(geometry.num_cells, dtype=torch.bool, device=device)
    if candidates.numel() == 0 or points.numel() == 0:
        return mask.reshape(geometry.shape)
    target_flat = geometry.flat_index(candidates)
    centres = geometry.cell_to_world(candidates).to(device)
    world = pack_labels(labels.unsqueeze(0))
    points = points.to(device=device, dtype=torch.float64)
    if regions is not None:
        half = geometry.resolution / 2  # boxes padded so no solid cell pokes out of them
        regions = regions.to(device=device, dtype=torch.float64) + torch.tensor([-half, half], device=device)[:, None]
    # Viewpoints in chunks; a cell seen from one chunk is not tried again from the next, so
    # later chunks cast only towards the cells still hidden (most are found early).
    pending = torch.arange(target_flat.numel(), device=device)
    for begin in range(0, points.shape[0], chunk):
        if pending.numel() == 0:
            break
        origins = points[begin : begin + chunk]
        offsets = centres[pending].unsqueeze(0) - origins.unsqueeze(1)
        dist = offsets.norm(dim=-1)
        dirs = offsets / dist.unsqueeze(-1)
        start = None if regions is None else _first_entry(origins, dirs, dist, regions)
        cast = cast_rays(
            world,
            geometry,
            origins,
            dirs,
            dist.clamp(max=max_range),
            start=start,
            world_index=torch.zeros(origins.shape[0], dtype=torch.long, device=device),
        )
        hit_points = origins.unsqueeze(1) + (cast.distance + _NUDGE * geometry.resolution).unsqueeze(-1) * dirs
        hit_cells = geometry.world_to_cell(torch.nan_to_num(hit_points, posinf=-1.0))
        target = target_flat[pending]
        reached = (torch.isfinite(cast.distance) & (geometry.flat_index(hit_cells) == target.unsqueeze(0))).any(dim=0)
        mask[target[reached]] = True
        pending = pending[~reached]
    return mask.reshape(geometry.shape)


def _first_entry(origins: torch.Tensor, dirs: torch.Tensor, dist: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """``(V, T)`` distance at which each segment first enters any box (0 if it starts in one)."""
    o = origins[:, None, None, :]  # V, 1, 1, 3
    d = dirs[:, :, None, :]  # V, T, 1, 3
    moving = d != 0
    safe = torch.where(moving, d, torch.ones_like(d))
    ta = (boxes[:, 0] - o) / safe  # V, T, P, 3
    tb = (boxes[:, 1] - o) / safe
    inside = (o >= boxes[:, 0]) & (o <= boxes[:, 1])
    t_lo = torch.where(moving, torch.minimum(ta, tb), torch.where(inside, -torch.inf, torch.inf)).amax(-1)
    t_hi = torch.where(moving, torch.maximum(ta, tb), torch.where(inside, torch.inf, -torch.inf)).amin(-1)
    t_lo = t_lo.clamp(min=0.0)
    crosses = (t_lo <= t_hi) & (t_lo <= dist[..., None])
    entry = torch.where(crosses, t_lo, torch.full_like(t_lo, torch.inf)).amin(-1)
    return torch.where(torch.isfinite(entry), entry, torch.zeros_like(entry))


def _has_free_neighbour(solid: torch.Tensor) -> torch.Tensor:
    """Cells with at least one non-solid face neighbour (the grid's outside counts as free)."""
    padded = torch.nn.functional.pad(solid.to(torch.uint8)[None, None], (1, 1, 1, 1, 1, 1), value=0)[0, 0].bool()
    core = padded[1:-1, 1:-1, 1:-1]
    free = torch.zeros_like(core)
    for axis in range(3):
        for shift in (-1, 1):
            free |= ~torch.roll(padded, shifts=shift, dims=axis)[1:-1, 1:-1, 1:-1]
    return free


_CACHE: OrderedDict[tuple, torch.Tensor] = OrderedDict()
_CACHE_SIZE = 32


def observable_cells(scene: Scene, config: ObservabilityConfig | None = None, use_cache: bool = True) -> torch.Tensor:
    """Observable-cell mask ``(X, Y, Z)`` of a scene, cached per scene seed and layout.

    The cache key is the scene's seed, its plants' placements and the config, so two
    scenes made from the same seed and config share one computation.
    """
    config = config or ObservabilityConfig()
    key = (
        scene.seed,
        scene.ground_truth.geometry,
        tuple((p.name, p.position, p.swap_xy, p.flip_x, p.flip_y, p.yaw) for p in scene.plants),
        config,
    )
    if use_cache and key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    geometry = scene.ground_truth.geometry
    points = viewpoints(geometry, scene.collision_boxes, config)
    mask = observable_mask(
        scene.ground_truth.labels, geometry, points, config.max_range, config.chunk, regions=scene.collision_boxes
    )
    if use_cache:
        _CACHE[key] = mask
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return mask
