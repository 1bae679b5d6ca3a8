"""Voxel cells as a triangle mesh: the outer faces of a set of cells, for physics engines.

A simulator that renders or collides with a plant needs its surface, not its cells; the
surface of the labelled cells is exact with respect to the grid (a ray that hits the mesh
hits a cell face), so what a simulated camera measures lands in the right cells.

>>> import numpy as np
>>> mask = np.zeros((3, 3, 3), dtype=bool); mask[1, 1, 1] = True
>>> vertices, faces = voxel_surface(mask, origin=(0.0, 0.0, 0.0), resolution=0.1)
>>> faces.shape  # a cube: 6 faces of 2 triangles
(12, 3)
>>> vertices.min(axis=0).round(3).tolist(), vertices.max(axis=0).round(3).tolist()
([0.1, 0.1, 0.1], [0.2, 0.2, 0.2])
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["voxel_surface"]

# Per face direction: the four corners of the face of a unit cell, counter-clockwise seen
# from outside (so the normals point out).
_FACES = {
    (-1, 0, 0): [(0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0)],
    (1, 0, 0): [(1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)],
    (0, -1, 0): [(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)],
    (0, 1, 0): [(0, 1, 0), (0, 1, 1), (1, 1, 1), (1, 1, 0)],
    (0, 0, -1): [(0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 0, 0)],
    (0, 0, 1): [(0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
}


def voxel_surface(mask: np.ndarray, origin: Sequence[float], resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(V, 3)`` (metres) and triangles ``(F, 3)`` of the faces between filled and
    empty cells of ``mask`` ``(X, Y, Z)`` (cells outside the mask count as empty)."""
    filled = np.pad(np.asarray(mask, dtype=bool), 1)
    vertices, faces = [], []
    count = 0
    for (dx, dy, dz), corners in _FACES.items():
        neighbour = np.roll(filled, shift=(-dx, -dy, -dz), axis=(0, 1, 2))
        cells = np.argwhere(filled & ~neighbour) - 1  # back to mask coordinates
        if len(cells) == 0:
            continue
        quad = cells[:, None, :] + np.array(corners)[None]  # (n, 4, 3) lattice corners
        vertices.append(quad.reshape(-1, 3))
        base = count + 4 * np.arange(len(cells))[:, None]
        faces.append(np.concatenate((base + np.array([0, 1, 2]), base + np.array([0, 2, 3]))))
        count += 4 * len(cells)
    if not vertices:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    points = np.asarray(origin, dtype=np.float64) + np.concatenate(vertices) * resolution
    return points, np.concatenate(faces).astype(np.int64)
