"""The voxel world: labels, grid geometry, the batched belief map and file formats."""

from vpp.world.belief import BeliefMap, Coverage, CoverageTargets
from vpp.world.grid import GridGeometry, LabelGrid
from vpp.world.labels import NUM_LABELS, SOLID_LABELS, Label

__all__ = [
    "NUM_LABELS",
    "SOLID_LABELS",
    "BeliefMap",
    "Coverage",
    "CoverageTargets",
    "GridGeometry",
    "Label",
    "LabelGrid",
]
