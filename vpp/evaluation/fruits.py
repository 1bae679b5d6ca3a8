"""Fruit metrics of the paper's robot-arm experiment: the belief's ROI cells as fruit detections.

After the group's evaluator, ``Evaluator::processDetectedRoisOld`` in ``rvp_evaluation``
(``src/evaluator.cpp``), which reads every ROI cell of the planner's map, true or not:

- :func:`belief_roi_cells`: the cells the belief labels ROI (``RoiOcTree::computeRoiKeys``
  in ``octomap_vpp``), false detections included;
- :func:`roi_clusters`: their connected components, 18-connected, components under 10
  cells dropped (``RoiOcTree::computeClusters`` in ``octomap_vpp``,
  ``include/octomap_vpp/RoiOcTree.h``), each with its centre (the mean of its cell
  centres) and bounding box;
- :func:`covered_volume`: the share of the ground-truth fruit boxes' volume that lies
  inside some cluster box (the evaluator's "Covered ROI volume");
- :func:`match_fruits`: fruits matched to clusters within ``max_distance`` (0.20 m),
  greedily, closest pair first (``Evaluator::computePairsAndDistances``); the ROI
  percentage is the matched share of the fruits; each match has two volume accuracies,
  the evaluator's ``1 - |detected - true| / true`` and vpp's smaller box volume over the
  larger (1 when they agree, never negative);
- :func:`roi_keys`: the ROI cells that are (true) or are not (false) ROI in the truth.

Where vpp differs from the evaluator:

- *ROI cell*: the belief's label (occupied and ROI log-odds above 0); the evaluator's
  ``RoiOcTree::isNodeROI`` reads the ROI log-odds alone, so a cell since passed as free
  stays ROI there.
- *True ROI cell*: a cell the ground truth labels ROI; the evaluator counts any cell
  inside a fruit's bounding box (its ``gtRoiKeys``).
- *Boxes*: vpp's cluster and fruit boxes run to the outer cell faces (covered volume,
  vpp's accuracy); the evaluator's span the cell centres (``getClusterCentersWithVolume``,
  ``GtOctreeLoader::updateGroundtruth``), one cell less per axis, and
  ``volume_accuracy_rvp`` uses those spans as it does. For the covered volume the
  evaluator centres a cluster's box on the mean of its cells and counts the keys inside;
  vpp keeps the cells' own box and samples the fruit boxes on a 5 mm lattice.
- *Version*: the evaluator's later ``processDetectedRois`` gives each ROI cell the fruit
  whose cells hold it, with no clustering; vpp follows the clustering one above.
- *Ties*: equally distant pairs are matched in a fixed order (the evaluator's heap
  leaves it open).

>>> import torch
>>> from vpp.world import GridGeometry
>>> from vpp.scene.templates import Fruit
>>> geo = GridGeometry((0, 0, 0), 0.1, (10, 10, 10))
>>> plate = torch.cartesian_prod(torch.arange(1, 6), torch.arange(1, 3), torch.tensor([1]))
>>> speck = torch.tensor([[8, 8, 8]])
>>> clusters = roi_clusters(torch.cat((plate, speck)), geo)  # the speck is under 10 cells
>>> [c.num_cells for c in clusters]
[10]
>>> fruit = Fruit((0.35, 0.25, 0.15), (0.1, 0.1, 0.1), (0.6, 0.4, 0.2), 10)
>>> match_fruits(clusters, [fruit]).roi_percentage
1.0
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from vpp.scene.templates import Fruit
from vpp.world.belief import BeliefMap
from vpp.world.grid import GridGeometry
from vpp.world.labels import Label

if TYPE_CHECKING:  # only a type: the metrics themselves need no env
    from vpp.envs.base import ViewPlanningEnv

__all__ = [
    "CONNECTIVITY",
    "FRUIT_KEYS",
    "MIN_CLUSTER_CELLS",
    "FruitMatch",
    "RoiCluster",
    "belief_roi_cells",
    "covered_volume",
    "env_fruit_metrics",
    "fruit_metrics",
    "match_fruits",
    "roi_clusters",
    "roi_keys",
]

#: The fruit metrics the evaluation records per step: ``fruit_`` + a key of
#: :func:`fruit_metrics` (the arm env's runs). The first three are the older columns.
FRUIT_KEYS = (
    "fruit_covered_volume",
    "fruit_roi_percentage",
    "fruit_true_roi_keys",
    "fruit_false_roi_keys",
    "fruit_clusters",
    "fruit_matched_clusters",
    "fruit_volume_accuracy",
    "fruit_volume_accuracy_rvp",
)

#: ``RoiOcTree::computeClusters``: face and edge neighbours (``nb18Lut``), and its
#: ``min_cluster_size`` default (a later revision of ``octomap_vpp`` lowers it to 4).
CONNECTIVITY = 18
MIN_CLUSTER_CELLS = 10


@dataclass(frozen=True)
class RoiCluster:
    """One group of connected ROI cells, in world metres.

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
        return _box_volume(self)


def _box_volume(item: RoiCluster | Fruit, shrink: float = 0.0) -> float:
    """Volume of the box, each edge ``shrink`` shorter (one cell: the cell-centre span)."""
    return math.prod(max(hi - lo - shrink, 0.0) for lo, hi in zip(item.box_min, item.box_max, strict=True))


def belief_roi_cells(belief: BeliefMap, index: int) -> torch.Tensor:
    """Flat indices ``(K,)`` (ascending) of every cell environment ``index``'s belief labels
    ROI, true or not: what ``belief.labels()[index] == Label.ROI`` finds, read faster.

    A full label pass decodes both code bytes of every cell: 0.22-0.35 s at the arm's 8 M
    cells on a 2-core CPU, four times its step, and the runner records every step. ROI
    needs an ROI log-odds above 0, so one comparison of the ROI bytes picks the few
    candidates (5 ms) and the belief labels only those (ideal mode: the true label bits).

    >>> from vpp.world import GridGeometry
    >>> belief = BeliefMap(GridGeometry((0, 0, 0), 0.1, (4, 4, 4)), batch_size=1, mode="probabilistic")
    >>> env, flat = torch.zeros(3, dtype=torch.long), torch.tensor([5, 9, 6])
    >>> _ = belief.integrate(env, flat, torch.tensor([True, True, False]), env[:0], flat[:0])
    >>> belief_roi_cells(belief, 0).tolist()
    [5, 9]
    """
    return belief.roi_cells(index)


def _offsets(connectivity: int) -> np.ndarray:
    """Half of the neighbour offsets (each edge found once) for 6-, 18- or 26-connectivity."""
    if connectivity not in (6, 18, 26):
        raise ValueError(f"roi_clusters: connectivity must be 6, 18 or 26, got {connectivity!r}")
    reach = {6: 1, 18: 2, 26: 3}[connectivity]  # how many axes a neighbour may differ in
    every = [o for o in itertools.product((-1, 0, 1), repeat=3) if 0 < sum(map(abs, o)) <= reach]
    return np.array([o for o in every if o > (0, 0, 0)], dtype=np.int64)


def roi_clusters(
    cells: torch.Tensor,
    geometry: GridGeometry,
    connectivity: int = CONNECTIVITY,
    min_cells: int = MIN_CLUSTER_CELLS,
) -> list[RoiCluster]:
    """Connected components of the cells ``(K, 3)`` (integer cell coordinates) with at
    least ``min_cells`` cells, largest first.

    The defaults are ``RoiOcTree::computeClusters``'s: 18-connected, under 10 cells
    dropped. Works on the list of cells, not the dense grid: a few thousand cells of a
    24-million-cell world cost milliseconds.

    >>> geo = GridGeometry((0, 0, 0), 0.1, (4, 4, 4))
    >>> pair = torch.tensor([[0, 0, 0], [1, 1, 1]])  # corner to corner
    >>> len(roi_clusters(pair, geo, min_cells=1)), len(roi_clusters(pair, geo, 26, min_cells=1))
    (2, 1)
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
    _, label = connected_components(graph, directed=False)
    sizes = np.bincount(label)
    origin, res = np.asarray(geometry.origin), geometry.resolution
    clusters = []
    for k in np.flatnonzero(sizes >= min_cells):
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
        volume_accuracy: per pair, the smaller box volume over the larger (vpp's).
        volume_accuracy_rvp: per pair, ``1 - |detected - true| / true`` of the cell-centre
            span volumes (the evaluator's; negative beyond twice the true volume, 0 for a
            fruit one cell thin).
    """

    pairs: tuple[tuple[int, int, float], ...]
    roi_percentage: float
    volume_accuracy: tuple[float, ...]
    volume_accuracy_rvp: tuple[float, ...] = ()


def match_fruits(
    clusters: Sequence[RoiCluster], fruits: Sequence[Fruit], max_distance: float = 0.2, resolution: float = 0.0
) -> FruitMatch:
    """Match fruits to clusters within ``max_distance`` of their centres, closest pair first.

    As ``Evaluator::computePairsAndDistances``: a fruit's centre is the middle of its box
    (``GtOctreeLoader``'s fruit location), a cluster's the mean of its cells; the closest
    remaining fruit-cluster pair is matched, both leave the pool, and so on; a fruit whose
    only nearby cluster went to a closer fruit stays unmatched. ``resolution`` (the grid's)
    turns the boxes into the evaluator's cell-centre spans for ``volume_accuracy_rvp``.

    >>> fruit = Fruit((0.25, 0.25, 0.25), (0.0, 0.0, 0.0), (0.5, 0.5, 0.5), 8)
    >>> twice = RoiCluster((0.25, 0.25, 0.3), (0.0, 0.0, 0.0), (0.5, 0.5, 1.0), 16)  # twice as tall
    >>> match = match_fruits([twice], [fruit])
    >>> match.volume_accuracy, match.volume_accuracy_rvp
    ((0.5,), (0.0,))
    """
    if not fruits or not clusters:
        return FruitMatch((), 0.0, (), ())
    f = np.array([_box_centre(fr) for fr in fruits], dtype=np.float64)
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
    ours = tuple(_ratio_accuracy(_box_volume(clusters[j]), _box_volume(fruits[i])) for i, j, _ in pairs)
    rvp = tuple(
        _rvp_accuracy(_box_volume(clusters[j], resolution), _box_volume(fruits[i], resolution)) for i, j, _ in pairs
    )
    return FruitMatch(tuple(pairs), len(pairs) / len(fruits), ours, rvp)


def _box_centre(fruit: Fruit) -> tuple[float, ...]:
    return tuple((lo + hi) / 2 for lo, hi in zip(fruit.box_min, fruit.box_max, strict=True))


def _ratio_accuracy(found: float, truth: float) -> float:
    """vpp's: the smaller volume over the larger."""
    return min(truth, found) / max(truth, found) if max(truth, found) > 0 else 0.0


def _rvp_accuracy(found: float, truth: float) -> float:
    """The evaluator's ``1 - |ds - gs| / gs``."""
    return 1.0 - abs(found - truth) / truth if truth > 0 else 0.0


def roi_keys(found_roi: torch.Tensor, truth: torch.Tensor) -> tuple[int, int]:
    """``(true, false)`` counts of ROI cells (flat indices) that are / are not ROI in
    ``truth`` (flat label codes of the grid)."""
    labels = truth.reshape(-1)[found_roi.reshape(-1).to(truth.device)]
    true = int((labels == Label.ROI).sum())
    return true, int(found_roi.numel()) - true


def fruit_metrics(
    roi_cells: torch.Tensor,
    geometry: GridGeometry,
    fruits: Sequence[Fruit],
    truth: torch.Tensor | None = None,
    max_distance: float = 0.2,
    min_cells: int = MIN_CLUSTER_CELLS,
) -> dict[str, float]:
    """All fruit metrics of one environment from its ROI cells (flat indices, -1 ignored).

    Returns ``covered_volume``, ``roi_percentage``, ``volume_accuracy`` and
    ``volume_accuracy_rvp`` (means over the matches, 0 without), ``clusters`` (all,
    under ``min_cells`` dropped) and ``matched_clusters`` and, with ``truth`` (flat label
    codes), ``true_roi_keys`` and ``false_roi_keys``. Pass all the belief's ROI cells
    (:func:`belief_roi_cells`, or :func:`env_fruit_metrics` for an env), not
    ``found_cells("roi")``: that lists only true ROI cells, so no false detection shows.
    """
    flat = roi_cells.reshape(-1)
    flat = flat[flat >= 0]
    clusters = roi_clusters(geometry.unflat_index(flat.cpu()), geometry, min_cells=min_cells)
    match = match_fruits(clusters, fruits, max_distance, geometry.resolution)
    out = {
        "covered_volume": covered_volume(clusters, fruits),
        "roi_percentage": match.roi_percentage,
        "volume_accuracy": _mean(match.volume_accuracy),
        "volume_accuracy_rvp": _mean(match.volume_accuracy_rvp),
        "clusters": float(len(clusters)),
        "matched_clusters": float(len(match.pairs)),
    }
    if truth is not None:
        out["true_roi_keys"], out["false_roi_keys"] = (float(v) for v in roi_keys(flat, truth))
    return out


def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if values else 0.0


def env_fruit_metrics(
    env: ViewPlanningEnv, index: int, max_distance: float = 0.2, min_cells: int = MIN_CLUSTER_CELLS
) -> dict[str, float]:
    """:func:`fruit_metrics` of environment ``index`` of ``env`` (the base env, under any
    transforms): every ROI cell of its belief against its scene's fruits and truth, so
    every key of :data:`FRUIT_KEYS` is there.

    >>> from vpp.envs import P3DEnv
    >>> from vpp.scene import SceneConfig
    >>> env = P3DEnv(num_envs=1, scene=SceneConfig(world_size=(1.5, 1.5, 1.0), resolution=0.05, num_plants=1))
    >>> _ = env.reset()
    >>> sorted(f"fruit_{key}" for key in env_fruit_metrics(env, 0)) == sorted(FRUIT_KEYS)
    True
    """
    scene = env.scene_of(index)
    truth = scene.ground_truth.labels.reshape(-1)
    cells = belief_roi_cells(env.belief, index)
    return fruit_metrics(cells, env.geometry, scene.fruits, truth, max_distance, min_cells)
