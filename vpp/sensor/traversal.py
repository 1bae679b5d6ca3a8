"""Exact voxel traversal (Amanatides & Woo, 1987) in plain, batched torch.

This is the *reference* implementation: simple, device-agnostic, vectorised over all rays
of all environments (every ray advances one cell per iteration), and the oracle the fast
kernels in :mod:`vpp.sensor.kernels` are tested against. It is also what the OctoMap-mode
belief update uses to enumerate the cells between the camera and each measured point.

A ray visits, in order, every cell its segment ``[0, max_range]`` passes through, and stops
early at the first cell for which ``stop`` is true (when a stop grid is given). Ties (a ray
through a cell edge) step the lowest axis first, the same rule as the kernels.

>>> from vpp.world import GridGeometry
>>> geo = GridGeometry((0, 0, 0), 1.0, (4, 1, 1))
>>> t = traverse(geo, torch.tensor([[[0.5, 0.5, 0.5]]]), torch.tensor([[[1.0, 0.0, 0.0]]]), 2.2)
>>> t.flat.tolist()  # cells 0, 1 and 2 (the segment ends inside cell 2)
[0, 1, 2]
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from vpp.world.belief import KNOWN_BIT, LABEL_MASK, labels_from_codes
from vpp.world.grid import GridGeometry

_INF = float("inf")


@dataclass
class Traversal:
    """All cells visited by a batch of rays, as a flat list, plus per-ray stopping cells.

    Attributes:
        env: ``(N,)`` environment index of each visited cell (int64).
        ray: ``(N,)`` ray index within its environment.
        flat: ``(N,)`` flat cell index (``GridGeometry.flat_index``).
        t_enter: ``(N,)`` distance (metres) along the ray where it enters the cell.
        t_exit: ``(N,)`` distance where it leaves the cell or its segment ends, whichever
            comes first (for a stopping cell: where it would have left it).
        hit_flat: ``(B, R)`` flat index of the cell where the ray stopped on ``stop``, -1 if none.
        hit_distance: ``(B, R)`` entry distance of that cell, ``inf`` if none.

    The stopping cell itself is included in the visited list.
    """

    env: torch.Tensor
    ray: torch.Tensor
    flat: torch.Tensor
    t_enter: torch.Tensor
    t_exit: torch.Tensor
    hit_flat: torch.Tensor
    hit_distance: torch.Tensor


def _clip_to_grid(
    geometry: GridGeometry, origins: torch.Tensor, directions: torch.Tensor, t_max: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Slab test: the ray parameter interval ``[t0, t1]`` inside the grid box, in cell units."""
    lower = torch.zeros(3, dtype=origins.dtype, device=origins.device)
    upper = torch.tensor(geometry.shape, dtype=origins.dtype, device=origins.device)
    moving = directions != 0
    safe = torch.where(moving, directions, torch.ones_like(directions))
    # Divide (not multiply by a reciprocal) so the numbers match the kernels' bit for bit.
    ta = (lower - origins) / safe
    tb = (upper - origins) / safe
    tlo = torch.where(moving, torch.minimum(ta, tb), torch.full_like(ta, -_INF))
    thi = torch.where(moving, torch.maximum(ta, tb), torch.full_like(tb, _INF))
    # A ray parallel to a slab is inside it for all t, or never.
    outside = (~moving & ((origins < lower) | (origins >= upper))).any(dim=-1)
    t0 = torch.clamp(tlo.amax(dim=-1), min=0.0)
    t1 = torch.where(outside, torch.full_like(t_max, -1.0), torch.minimum(thi.amin(dim=-1), t_max))
    return t0, t1


def traverse(
    geometry: GridGeometry,
    origins: torch.Tensor,
    directions: torch.Tensor,
    max_range: float | torch.Tensor,
    stop: torch.Tensor | None = None,
    stop_index: torch.Tensor | None = None,
) -> Traversal:
    """Traverse rays through a grid.

    Args:
        geometry: the grid.
        origins: ``(B, R, 3)`` or ``(B, 1, 3)`` ray origins, metres (world frame).
        directions: ``(B, R, 3)`` unit directions.
        max_range: scalar or ``(B, R)`` segment length in metres along each ray.
        stop: optional boolean ``(G, X, Y, Z)``: a ray stops at (and includes) the first
            cell where it is true, e.g. ``ground_truth >= OCCUPIED``.
        stop_index: ``(B,)`` which of the ``G`` stop grids each environment uses
            (default ``arange(B)``; pass zeros to share one grid).

    Returns:
        A :class:`Traversal` of all visited cells.
    """
    device = directions.device
    B, R, _ = directions.shape
    res = geometry.resolution
    shape = torch.tensor(geometry.shape, device=device)
    # Work in float64 cell units so the reference is as exact as the data allows.
    grid_origin = torch.tensor(geometry.origin, dtype=torch.float64, device=device)
    o = ((origins.to(torch.float64) - grid_origin) / res).expand(B, R, 3).reshape(-1, 3)
    d = directions.to(torch.float64).reshape(-1, 3)
    t_max = torch.as_tensor(max_range, dtype=torch.float64, device=device).expand(B, R).reshape(-1) / res
    t0, t1 = _clip_to_grid(geometry, o, d, t_max)

    env_of_ray = torch.arange(B, device=device).repeat_interleave(R)
    ray_of_ray = torch.arange(R, device=device).repeat(B)
    if stop is not None:
        stop_flat = stop.reshape(stop.shape[0], -1)
        stop_index = torch.arange(B, device=device) if stop_index is None else stop_index.to(device)

    start = o + t0.unsqueeze(-1) * d
    cell = torch.floor(start).long()
    cell = torch.minimum(torch.maximum(cell, torch.zeros_like(cell)), shape - 1)  # entry on the far face
    step = torch.sign(d).long()
    moving = d != 0
    safe = torch.where(moving, d, torch.ones_like(d))
    boundary = cell.to(torch.float64) + (step > 0).to(torch.float64)
    t_next = torch.where(moving, (boundary - o) / safe, torch.full_like(d, _INF))
    t_delta = torch.where(moving, (1.0 / safe).abs(), torch.full_like(d, _INF))

    active = torch.nonzero(t0 < t1).squeeze(-1)  # rays that enter the grid at all
    t_cur = t0.clone()
    hit_flat = torch.full((B * R,), -1, dtype=torch.long, device=device)
    hit_t = torch.full((B * R,), _INF, dtype=torch.float64, device=device)
    out_rays, out_flat, out_t, out_exit = [], [], [], []
    while active.numel() > 0:
        c = cell[active]
        flat = (c[:, 0] * geometry.shape[1] + c[:, 1]) * geometry.shape[2] + c[:, 2]
        out_rays.append(active)
        out_flat.append(flat)
        out_t.append(t_cur[active])
        keep = torch.ones_like(active, dtype=torch.bool)
        if stop is not None:
            stopped = stop_flat[stop_index[env_of_ray[active]], flat]
            hit_flat[active[stopped]] = flat[stopped]
            hit_t[active[stopped]] = t_cur[active[stopped]]
            keep &= ~stopped
        # Advance along the axis whose boundary comes first (lowest axis on ties).
        tn = t_next[active]
        axis = torch.argmin(tn, dim=-1)
        t_new = tn.gather(1, axis.unsqueeze(1)).squeeze(1)
        out_exit.append(torch.minimum(t_new, t1[active]))
        rows = torch.arange(active.numel(), device=device)
        c[rows, axis] += step[active][rows, axis]
        tn[rows, axis] += t_delta[active][rows, axis]
        inside = ((c >= 0) & (c < shape)).all(dim=-1)
        keep &= inside & (t_new < t1[active])
        cell[active] = c
        t_next[active] = tn
        t_cur[active] = t_new
        active = active[keep]

    rays = torch.cat(out_rays) if out_rays else torch.zeros(0, dtype=torch.long, device=device)
    no_t = torch.zeros(0, dtype=torch.float64, device=device)
    return Traversal(
        env=env_of_ray[rays],
        ray=ray_of_ray[rays],
        flat=torch.cat(out_flat) if out_flat else torch.zeros(0, dtype=torch.long, device=device),
        t_enter=(torch.cat(out_t) * res) if out_t else no_t,
        t_exit=(torch.cat(out_exit) * res) if out_exit else no_t,
        hit_flat=hit_flat.reshape(B, R),
        hit_distance=(hit_t * res).reshape(B, R),
    )


def segment_histogram_reference(
    cells: torch.Tensor,
    geometry: GridGeometry,
    origins: torch.Tensor,
    directions: torch.Tensor,
    max_distance: float,
    segments: int,
    *,
    roi_codes: torch.Tensor | None = None,
) -> torch.Tensor:
    """:func:`vpp.sensor.kernels.segment_histogram` in plain torch: the oracle for its tests.

    Every cell each ray passes within ``max_distance`` (no stopping at solid cells) is
    counted under its belief label, in the distance segment holding the midpoint of the
    ray's interval inside the cell. Same arguments and result as the kernel.
    """
    B, R, _ = directions.shape
    t = traverse(geometry, origins.unsqueeze(1), directions, max_distance)
    value = cells[t.env, t.flat]
    if roi_codes is None:
        label = torch.where(value >= KNOWN_BIT, value & LABEL_MASK, torch.zeros_like(value))
    else:
        label = labels_from_codes(value, roi_codes[t.env, t.flat])
    mid = 0.5 * (t.t_enter + t.t_exit)
    seg = torch.floor(mid / (max_distance / segments)).long().clamp(0, segments - 1)
    key = ((t.env * R + t.ray) * segments + seg) * 4 + label.long()
    counts = torch.bincount(key, minlength=B * R * segments * 4)
    return counts.reshape(B, R, segments, 4).to(torch.int32)
