"""Fruit metrics of the paper's robot-arm experiment: found ROI cells as fruit detections.

The found ROI cells are grouped into clusters (connected components, 26-connected by
default), each cluster taken as its bounding box, and compared with the scene's
ground-truth fruits:

- :func:`covered_volume`: the share of the ground-truth fruit volume (their boxes) that
  lies inside some cluster box;
- :func:`match_fruits`: ground-truth fruits matched to clusters whose centre is within
  ``max_distance`` (0.20 m), greedily, closest pair first; the ROI percentage is the
  matched share of the fruits, and each match has a volume accuracy (the smaller box
  volume over the larger, 1 when they agree);
- :func:`roi_keys`: found ROI cells that are (true) or are not (false) ROI in the truth.

>>> import torch
>>> from vpp.world import GridGeometry
>>> from vpp.scene.templates import Fruit
>>> geo = GridGeometry((0, 0, 0), 0.1, (10, 10, 10))
>>> found = torch.tensor([[1, 1, 1], [1, 1, 2], [7, 7, 7]])  # two blobs
>>> clusters = roi_clusters(found, geo)
>>> [c.num_cells for c in clusters]
[2, 1]
>>> fruit = Fruit((0.15, 0.15, 0.2), (0.1, 0.1, 0.1), (0.2, 0.2, 0.3), 2)
>>> match_fruits(clusters, [fruit]).roi_percentage
1.0
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from vpp.scene.templates import Fruit
from vpp.world.grid import GridGeometry
from vpp.world.labels import Label

__all__ = [
    "FRUIT_KEYS",
    "FruitMatch",
    "RoiCluster",
    "covered_volume",
    "fruit_metrics",
    "match_fruits",
    "roi_clusters",
    "roi_keys",
]

#: The fruit metrics the evaluation records per step: ``fruit_`` + a key of
#: :func:`fruit_metrics` (the arm env's runs).
FRUIT_KEYS = ("fruit_covered_volume", "fruit_roi_percentage", "fruit_true_roi_keys")


@dataclass(frozen=True)
class RoiCluster:
    """One group of connected found ROI cells, in world metres.

    Attributes:
        centre: mean of its cell centres.
        box_min, box_max: its bounding box (outer cell faces).
        num_cells: how many cells it holds.
    """

    centre: tuple[float, float, float]
    box_min: tuple[float, float, float]
    box_max: tuple[float, float, float]
    num_cells: int

    @property
    def volume(self) -> float:
        """Volume of the bounding box in cubic metres."""
        return math.prod(hi - lo for lo, hi in zip(self.box_min, self.box_max, strict=True))


def _offsets(connectivity: int) -> np.ndarray:
    """Half of the neighbour offsets (each edge found once) for 6- or 26-connectivity."""
    every = [o for o in itertools.product((-1, 0, 1), repeat=3) if any(o)]
    if connectivity == 6:
        every = [o for o in every if sum(map(abs, o)) == 1]
    elif connectivity != 26:
        raise ValueError(f"roi_clusters: connectivity must be 6 or 26, got {connectivity!r}")
    return np.array([o for o in every if o > (0, 0, 0)], dtype=np.int64)


def roi_clusters(cells: torch.Tensor, geometry: GridGeometry, connectivity: int = 26) -> list[RoiCluster]:
    """Connected components of the cells ``(K, 3)`` (integer cell coordinates), largest first.

    Works on the list of cells, not the dense grid: a few thousand found cells of a
    24-million-cell world cost milliseconds.
    """
    cells_np = np.unique(np.asarray(cells.cpu(), dtype=np.int64).reshape(-1, 3), axis=0)
    if len(cells_np) == 0:
        return []
    shape = np.array(geometry.shape, dtype=np.int64)
    keys = np.ravel_multi_index(cells_np.T, shape)  # sorted, as the rows are
    rows, cols = [], []
    for offset in _offsets(connectivity):
        other = cells_np + offset
        inside = ((other >= 0) & (other < shape)).all(axis=1)
        neighbour = np.full(len(cells_np), -1, dtype=np.int64)
        neighbour[inside] = np.ravel_multi_index(other[inside].T, shape)
        at = np.searchsorted(keys, neighbour).clip(max=len(keys) - 1)
        present = inside & (keys[at] == neighbour)
        rows.append(np.nonzero(present)[0])
        cols.append(at[present])
    i, j = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(i)), (i, j)), shape=(len(keys), len(keys)))
    count, label = connected_components(graph, directed=False)
    origin, res = np.asarray(geometry.origin), geometry.resolution
    clusters = []
    for k in range(count):
        member = cells_np[label == k]
        lower, upper = member.min(axis=0), member.max(axis=0) + 1
        clusters.append(
            RoiCluster(
                centre=tuple((origin + (member.mean(axis=0) + 0.5) * res).tolist()),
                box_min=tuple((origin + lower * res).tolist()),
                box_max=tuple((origin + upper * res).tolist()),
                num_cells=len(member),
            )
        )
    return sorted(clusters, key=lambda c: -c.num_cells)


def _boxes(items: Sequence[RoiCluster | Fruit]) -> np.ndarray:
    return np.array([[item.box_min, item.box_max] for item in items], dtype=np.float64).reshape(-1, 2, 3)


def covered_volume(clusters: Sequence[RoiCluster], fruits: Sequence[Fruit], resolution: float = 0.005) -> float:
    """Share of the fruits' box volume that lies inside the union of the cluster boxes.

    Each fruit box is sampled on a lattice of ``resolution`` metres; 0 when there are no
    fruits.
    """
    if not fruits:
        return 0.0
    boxes = _boxes(clusters)
    covered = total = 0.0
    for fruit in fruits:
        lo, hi = np.asarray(fruit.box_min), np.asarray(fruit.box_max)
        axes = [np.arange(a + resolution / 2, b, resolution) for a, b in zip(lo, hi, strict=True)]
        points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        if len(points) == 0:
            continue
        inside = ((points[:, None] >= boxes[None, :, 0]) & (points[:, None] <= boxes[None, :, 1])).all(-1).any(-1)
        volume = float(np.prod(hi - lo))
        covered += volume * float(inside.mean()) if len(boxes) else 0.0
        total += volume
    return covered / total if total > 0 else 0.0


@dataclass(frozen=True)
class FruitMatch:
    """Ground-truth fruits matched to clusters.

    Attributes:
        pairs: ``(fruit index, cluster index, centre distance in m)``, in matching order.
        roi_percentage: matched fruits / fruits (0 without fruits).
        volume_accuracy: per pair, the smaller box volume over the larger.
    """

    pairs: tuple[tuple[int, int, float], ...]
    roi_percentage: float
    volume_accuracy: tuple[float, ...]


def match_fruits(clusters: Sequence[RoiCluster], fruits: Sequence[Fruit], max_distance: float = 0.2) -> FruitMatch:
    """Match fruits to clusters within ``max_distance`` of their centres, closest pair first.

    Greedy as the reference: the closest remaining fruit-cluster pair is matched, both
    leave the pool, and so on; a fruit whose only nearby cluster went to a closer fruit
    stays unmatched.
    """
    if not fruits or not clusters:
        return FruitMatch((), 0.0, ())
    f = np.array([fr.centre for fr in fruits], dtype=np.float64)
    c = np.array([cl.centre for cl in clusters], dtype=np.float64)
    distance = np.linalg.norm(f[:, None] - c[None], axis=-1)
    order = np.argsort(distance, axis=None, kind="stable")
    used_f, used_c, pairs = set(), set(), []
    for flat in order:
        i, j = divmod(int(flat), len(clusters))
        if distance[i, j] > max_distance:
            break
        if i in used_f or j in used_c:
            continue
        used_f.add(i)
        used_c.add(j)
        pairs.append((i, j, float(distance[i, j])))
    accuracy = []
    for i, j, _ in pairs:
        truth = math.prod(hi - lo for lo, hi in zip(fruits[i].box_min, fruits[i].box_max, strict=True))
        found = clusters[j].volume
        accuracy.append(min(truth, found) / max(truth, found) if max(truth, found) > 0 else 0.0)
    return FruitMatch(tuple(pairs), len(pairs) / len(fruits), tuple(accuracy))


def roi_keys(found_roi: torch.Tensor, truth: torch.Tensor) -> tuple[int, int]:
    """``(true, false)`` counts of found ROI cells (flat indices) that are / are not ROI in
    ``truth`` (flat label codes of the grid)."""
    labels = truth.reshape(-1)[found_roi.reshape(-1).to(truth.device)]
    true = int((labels == Label.ROI).sum())
    return true, int(found_roi.numel()) - true


def fruit_metrics(
    found_roi: torch.Tensor,
    geometry: GridGeometry,
    fruits: Sequence[Fruit],
    truth: torch.Tensor | None = None,
    max_distance: float = 0.2,
) -> dict[str, float]:
    """All fruit metrics of one environment from its found ROI cells (flat indices, -1 ignored).

    Returns ``covered_volume``, ``roi_percentage``, ``volume_accuracy`` (mean over matches,
    0 without), ``clusters`` and, with ``truth`` (flat label codes), ``true_roi_keys`` and
    ``false_roi_keys``. With a P3D env: ``fruit_metrics(env.found_cells("roi")[b],
    env.geometry, env.episode_scene(b).scene.fruits)``.
    """
    flat = found_roi.reshape(-1)
    flat = flat[flat >= 0]
    clusters = roi_clusters(geometry.unflat_index(flat.cpu()), geometry)
    match = match_fruits(clusters, fruits, max_distance)
    out = {
        "covered_volume": covered_volume(clusters, fruits),
        "roi_percentage": match.roi_percentage,
        "volume_accuracy": float(np.mean(match.volume_accuracy)) if match.volume_accuracy else 0.0,
        "clusters": float(len(clusters)),
    }
    if truth is not None:
        out["true_roi_keys"], out["false_roi_keys"] = (float(v) for v in roi_keys(flat, truth))
    return out
