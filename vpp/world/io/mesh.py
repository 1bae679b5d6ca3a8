"""Triangle meshes to labelled voxel grids.

:func:`voxelize` turns ``(mesh, label)`` parts into a :class:`LabelGrid` whose origin is a
multiple of the resolution (so grids of the same resolution stamp into one another cell
for cell); :func:`load_mesh` does the same for any file ``trimesh`` reads, labelling the
parts by name.

A cell is marked when the mesh surface touches it (exact triangle/box overlap test, so a
thin leaf gives a voxel surface that no face-connected walk of cells can cross without
stepping on), and, with ``fill=True``, when it lies inside a closed surface.

>>> import trimesh
>>> from vpp.world.labels import Label
>>> box = trimesh.creation.box(extents=(0.1, 0.1, 0.1)).apply_translation((0.053, 0.053, 0.053))
>>> grid = voxelize([(box, Label.ROI)], resolution=0.01, fill=True)
>>> grid.geometry.shape, grid.count(Label.ROI)
((11, 11, 11), 1331)
"""

from __future__ import annotations

import fnmatch
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numba
import numpy as np
import torch
import trimesh
from scipy import ndimage

from vpp.world.grid import GridGeometry, LabelGrid
from vpp.world.io.errors import FileFormatError
from vpp.world.labels import Label

__all__ = ["load_mesh", "voxelize"]

# Slack of the triangle/box test, in cells: a face lying exactly on a cell boundary marks
# the cells on both sides rather than (through rounding) neither, which would leave a hole.
_EPS = 1e-7
# A part whose bounding box at the resolution holds more cells than this is almost surely in
# the wrong units (millimetres read as metres); refuse it rather than allocate it.
DEFAULT_MAX_CELLS = 1_000_000_000


def voxelize(
    parts: Sequence[tuple[trimesh.Trimesh, Label]],
    resolution: float,
    fill: bool | Sequence[bool] = False,
    bounds: Sequence[Sequence[float]] | None = None,
    max_cells: int = DEFAULT_MAX_CELLS,
) -> LabelGrid:
    """Voxelize labelled meshes into one grid; cells no part touches are ``FREE``.

    Args:
        parts: ``(mesh, label)`` pairs, in metres. Where parts overlap, the higher label code
            wins (ROI over OCCUPIED), whatever their order.
        resolution: cell edge in metres.
        fill: whether to fill the inside of each part's closed surface (one flag for all, or
            one per part): fruits are solids, leaves stay surfaces.
        bounds: ``(lower, upper)`` corners in metres of the grid to produce (snapped outwards
            to the resolution's grid; parts outside are clipped). By default, the tight
            bounding box of the marked cells.
        max_cells: refuse (``ValueError``) a part whose bounding box, or a grid that, holds
            more cells: usually a mesh in the wrong units.

    Returns:
        A grid whose origin is an integer multiple of ``resolution``.

    >>> stem = trimesh.creation.cylinder(radius=0.004, height=0.1)
    >>> fruit = trimesh.creation.icosphere(radius=0.02).apply_translation((0.0, 0.0, 0.06))
    >>> grid = voxelize([(stem, Label.OCCUPIED), (fruit, Label.ROI)], 0.01, fill=[False, True])
    >>> grid.count(Label.ROI) > 0 and grid.count(Label.OCCUPIED) > 0
    True
    """
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"voxelize: resolution must be a positive number of metres, got {resolution!r}")
    fills = [bool(fill)] * len(parts) if isinstance(fill, bool | np.bool_) else [bool(f) for f in fill]
    if len(fills) != len(parts):
        raise ValueError(f"voxelize: got {len(fills)} fill flags for {len(parts)} parts")
    rasters = [_rasterize(mesh, resolution, f, max_cells) for (mesh, _), f in zip(parts, fills, strict=True)]

    if bounds is not None:
        lower = np.floor(np.asarray(bounds[0], dtype=np.float64) / resolution + 1e-6).astype(np.int64)
        upper = np.ceil(np.asarray(bounds[1], dtype=np.float64) / resolution - 1e-6).astype(np.int64)
        if lower.shape != (3,) or upper.shape != (3,) or (upper <= lower).any():
            raise ValueError(f"voxelize: bounds must be (lower, upper) with lower < upper, got {bounds!r}")
    else:
        marked = [(start, mask) for start, mask in rasters if mask.any()]
        if not marked:
            raise ValueError("voxelize: the parts touch no cell (no parts, or only empty meshes)")
        # Tight box of the marked cells, not of the part boxes (which may hold empty margins).
        boxes = [(start + lo, start + hi) for start, mask in marked for lo, hi in [_mask_box(mask)]]
        lower = np.min([b[0] for b in boxes], axis=0)
        upper = np.max([b[1] for b in boxes], axis=0)

    shape = tuple(int(v) for v in upper - lower)
    if math.prod(shape) > max_cells:
        raise ValueError(f"voxelize: the grid would hold {shape} cells, over max_cells={max_cells:,}")
    labels = np.full(shape, int(Label.FREE), dtype=np.uint8)
    for (start, mask), (_, label) in zip(rasters, parts, strict=True):
        # Overlap of the part's box with the grid, in both frames.
        lo = np.maximum(start, lower)
        hi = np.minimum(start + mask.shape, upper)
        if (hi <= lo).any():
            continue
        dst = tuple(slice(a, b) for a, b in zip(lo - lower, hi - lower, strict=True))
        src = tuple(slice(a, b) for a, b in zip(lo - start, hi - start, strict=True))
        np.maximum(labels[dst], mask[src].astype(np.uint8) * np.uint8(int(label)), out=labels[dst])
    geometry = GridGeometry(origin=tuple(float(v) * resolution for v in lower), resolution=resolution, shape=shape)
    return LabelGrid(torch.from_numpy(labels), geometry)


def load_mesh(
    path: str | os.PathLike[str],
    resolution: float,
    label: Label = Label.OCCUPIED,
    part_labels: Mapping[str, Label] | None = None,
    scale: float = 1.0,
    fill: bool = False,
    max_cells: int = DEFAULT_MAX_CELLS,
) -> LabelGrid:
    """Load a mesh file (anything ``trimesh.load`` reads: obj, ply, stl, off, glb ...) as a grid.

    Args:
        path: the mesh file.
        resolution: cell edge in metres (after scaling).
        label: label of the parts that no ``part_labels`` pattern names.
        part_labels: maps a pattern to a label; a part (scene node or geometry name) takes the
            label of the first pattern that is a substring of its name or matches it as a glob,
            e.g. ``{"fruit*": Label.ROI}``.
        scale: factor from the file's units to metres (0.01 for a file in centimetres).
        fill: fill the inside of closed parts (see :func:`voxelize`).
        max_cells: size guard (see :func:`voxelize`).

    Raises:
        FileFormatError: unreadable file, no triangles, bad coordinates or a grid over
            ``max_cells`` (the message names the file).
        FileNotFoundError: no file at ``path``.

    >>> grid = load_mesh("plant.glb", 0.01, part_labels={"fruit": Label.ROI})  # doctest: +SKIP
    """
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"load_mesh: scale must be a positive number, got {scale!r}")
    parts = [
        (mesh.apply_scale(scale) if scale != 1.0 else mesh, _part_label(names, label, part_labels))
        for names, mesh in _load_parts(path)
    ]
    try:
        return voxelize(parts, resolution, fill=fill, max_cells=max_cells)
    except ValueError as exc:
        raise FileFormatError(path, str(exc)) from None


def _load_parts(path: str | os.PathLike[str]) -> list[tuple[tuple[str, ...], trimesh.Trimesh]]:
    """The triangle meshes of a file, in world placement, each with its candidate names."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"no such mesh file: {path}")
    try:
        # trimesh merges an OBJ's objects into one mesh unless told not to; keep them apart by name.
        options = {"split_objects": True, "group_material": False} if Path(path).suffix.lower() == ".obj" else {}
        loaded = trimesh.load(str(path), **options)
        if isinstance(loaded, trimesh.Trimesh):
            name = str(loaded.metadata.get("name") or Path(path).stem)
            parts = [((name,), loaded)]
        elif isinstance(loaded, trimesh.Scene):
            parts = []
            for node in loaded.graph.nodes_geometry:
                transform, geometry_name = loaded.graph[node]
                geometry = loaded.geometry.get(geometry_name)
                if isinstance(geometry, trimesh.Trimesh):
                    parts.append(((str(node), str(geometry_name)), geometry.copy().apply_transform(transform)))
        else:
            parts = []
    except Exception as exc:  # trimesh raises anything from KeyError to struct.error on bad files
        raise FileFormatError(path, f"cannot read mesh: {type(exc).__name__}: {exc}") from None
    parts = [(names, mesh) for names, mesh in parts if len(mesh.faces)]
    if not parts:
        raise FileFormatError(path, "holds no triangle mesh")
    for _, mesh in parts:
        if not np.isfinite(mesh.vertices).all():
            raise FileFormatError(path, "has non-finite vertex coordinates")
    return parts


def _part_label(names: Sequence[str], default: Label, part_labels: Mapping[str, Label] | None) -> Label:
    for pattern, part_label in (part_labels or {}).items():
        if any(pattern in name or fnmatch.fnmatchcase(name, pattern) for name in names):
            return Label(part_label)
    return Label(default)


def _mask_box(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower (inclusive) and upper (exclusive) cell of the set cells of a non-empty ``mask``."""
    lo, hi = [], []
    for axis in range(3):
        hit = np.flatnonzero(mask.any(axis=tuple(a for a in range(3) if a != axis)))
        lo.append(hit[0])
        hi.append(hit[-1] + 1)
    return np.array(lo, dtype=np.int64), np.array(hi, dtype=np.int64)


def _rasterize(mesh: trimesh.Trimesh, resolution: float, fill: bool, max_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """``(start, mask)``: boolean cells a mesh touches (and encloses, with ``fill``) from cell ``start``.

    Cell ``start + (i, j, k)`` spans ``[start + (i, j, k), start + (i, j, k) + 1) * resolution``.
    """
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if len(faces) == 0:
        return np.zeros(3, dtype=np.int64), np.zeros((1, 1, 1), dtype=bool)
    if not np.isfinite(vertices).all():
        raise ValueError("voxelize: mesh has non-finite vertex coordinates")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ValueError(f"voxelize: mesh faces index vertices outside 0..{len(vertices) - 1}")
    triangles = vertices[faces] / resolution
    # One free layer around the surface so that fill's flood from the border reaches everywhere outside.
    start = np.floor(triangles.reshape(-1, 3).min(axis=0) - _EPS).astype(np.int64) - 1
    stop = np.floor(triangles.reshape(-1, 3).max(axis=0) + _EPS).astype(np.int64) + 2
    shape = tuple(int(v) for v in stop - start)
    if math.prod(shape) > max_cells:
        raise ValueError(
            f"voxelize: a mesh spans {shape} cells at resolution {resolution} m ({math.prod(shape):,} cells, "
            f"over max_cells={max_cells:,}); is its scale right?"
        )
    mask = np.zeros(shape, dtype=bool)
    _mark_triangles(triangles - start, mask)
    if fill:
        mask = ndimage.binary_fill_holes(mask)
    return start, mask


@numba.njit(cache=True)
def _overlaps(v: np.ndarray, e: np.ndarray, half: float) -> bool:
    """Separating-axis test (Akenine-Möller) of triangle ``v`` (3x3, relative to a box centre) with a cube.

    ``e`` is scratch space for the edges; no allocation here, it runs once per candidate cell.
    """
    # Box face normals: the triangle's extent along each axis against the box's.
    for k in range(3):
        if min(v[0, k], v[1, k], v[2, k]) > half or max(v[0, k], v[1, k], v[2, k]) < -half:
            return False
    for i in range(3):
        for k in range(3):
            e[i, k] = v[(i + 1) % 3, k] - v[i, k]
    # Triangle normal: the plane against the box's projected radius.
    nx = e[0, 1] * e[1, 2] - e[0, 2] * e[1, 1]
    ny = e[0, 2] * e[1, 0] - e[0, 0] * e[1, 2]
    nz = e[0, 0] * e[1, 1] - e[0, 1] * e[1, 0]
    if abs(nx * v[0, 0] + ny * v[0, 1] + nz * v[0, 2]) > half * (abs(nx) + abs(ny) + abs(nz)):
        return False
    # The nine directions edge_i x unit_k: components (b, c) = (e_c, -e_b), zero along k.
    for i in range(3):
        for k in range(3):
            b = (k + 1) % 3
            c = (k + 2) % 3
            p0 = e[i, c] * v[0, b] - e[i, b] * v[0, c]
            p1 = e[i, c] * v[1, b] - e[i, b] * v[1, c]
            p2 = e[i, c] * v[2, b] - e[i, b] * v[2, c]
            r = half * (abs(e[i, c]) + abs(e[i, b]))
            if min(p0, p1, p2) > r or max(p0, p1, p2) < -r:
                return False
    return True


@numba.njit(cache=True)
def _mark_triangles(triangles: np.ndarray, mask: np.ndarray) -> None:
    """Set ``mask`` on every unit cell that a triangle ``(T, 3, 3)`` (cell units, from cell 0) touches.

    Only the cells near each triangle's plane are tested: columns along the normal's dominant
    axis, each clipped to the plane's span over the column, so a large slanted triangle costs
    its area in cells rather than its bounding-box volume.
    """
    half = 0.5 + _EPS
    v = np.empty((3, 3))
    e = np.empty((3, 3))
    n = np.empty(3)
    cell = np.empty(3, dtype=np.int64)
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for t in range(triangles.shape[0]):
        tri = triangles[t]
        n[0] = (tri[1, 1] - tri[0, 1]) * (tri[2, 2] - tri[0, 2]) - (tri[1, 2] - tri[0, 2]) * (tri[2, 1] - tri[0, 1])
        n[1] = (tri[1, 2] - tri[0, 2]) * (tri[2, 0] - tri[0, 0]) - (tri[1, 0] - tri[0, 0]) * (tri[2, 2] - tri[0, 2])
        n[2] = (tri[1, 0] - tri[0, 0]) * (tri[2, 1] - tri[0, 1]) - (tri[1, 1] - tri[0, 1]) * (tri[2, 0] - tri[0, 0])
        c = 0
        for k in range(1, 3):
            if abs(n[k]) > abs(n[c]):
                c = k
        if abs(n[c]) <= 1e-12:
            continue  # zero area: adds nothing to the surface
        a = (c + 1) % 3
        b = (c + 2) % 3
        for k in range(3):
            lo[k] = max(int(np.floor(min(tri[0, k], tri[1, k], tri[2, k]) - _EPS)), 0)
            hi[k] = min(int(np.floor(max(tri[0, k], tri[1, k], tri[2, k]) + _EPS)), mask.shape[k] - 1)
        d = n[0] * tri[0, 0] + n[1] * tri[0, 1] + n[2] * tri[0, 2]
        for ia in range(lo[a], hi[a] + 1):
            for ib in range(lo[b], hi[b] + 1):
                # The plane's coordinate along c over the column's square, at its four corners.
                cmin = np.inf
                cmax = -np.inf
                for pa in (ia - _EPS, ia + 1 + _EPS):
                    for pb in (ib - _EPS, ib + 1 + _EPS):
                        pc = (d - n[a] * pa - n[b] * pb) / n[c]
                        cmin = min(cmin, pc)
                        cmax = max(cmax, pc)
                k0 = max(lo[c], int(np.floor(cmin - _EPS)))
                k1 = min(hi[c], int(np.floor(cmax + _EPS)))
                cell[a] = ia
                cell[b] = ib
                for ic in range(k0, k1 + 1):
                    cell[c] = ic
                    for i in range(3):
                        for k in range(3):
                            v[i, k] = tri[i, k] - (cell[k] + 0.5)
                    if _overlaps(v, e, half):
                        mask[cell[0], cell[1], cell[2]] = True
