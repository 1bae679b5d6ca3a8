"""VisitMap: 3 x 3 x 3 blocks of 16^3 cells around the camera, counted when new."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from vpp.transforms import VisitMap
from vpp.world import GridGeometry

GEOMETRY = GridGeometry((0, 0, 0), 0.01, (400, 400, 150))


def _td(*positions):
    pose = torch.zeros(len(positions), 6)
    pose[:, :3] = torch.tensor(positions)
    return TensorDict({"pose": pose}, batch_size=[len(positions)])


def _new(visits, *positions):
    return visits(_td(*positions))["new_visits"].squeeze(-1).tolist()


def test_blocks_of_the_default_world():
    assert VisitMap(GEOMETRY).blocks == (25, 25, 10)


def test_first_visit_marks_27_blocks_then_moves_add_the_new_slab():
    visits = VisitMap(GEOMETRY)
    assert _new(visits, (2.0, 2.0, 0.75)) == [27]
    assert _new(visits, (2.05, 2.0, 0.75)) == [0]  # same block (16 cm blocks)
    assert _new(visits, (2.17, 2.0, 0.75)) == [9]  # one block on: a new 3 x 3 slab
    assert _new(visits, (2.0, 2.0, 0.75)) == [0]  # back: all known


def test_corner_counts_only_blocks_inside_the_world():
    assert _new(VisitMap(GEOMETRY), (0.01, 0.01, 0.01)) == [8]


def test_envs_are_independent_and_reset_clears_flagged_ones():
    visits = VisitMap(GEOMETRY)
    assert _new(visits, (1.0, 1.0, 0.5), (3.0, 3.0, 0.5)) == [27, 27]
    assert _new(visits, (3.0, 3.0, 0.5), (1.0, 1.0, 0.5)) == [27, 27]
    reset = TensorDict({"_reset": torch.tensor([[True], [False]])}, batch_size=[2])
    out = visits._reset(reset, _td((1.0, 1.0, 0.5), (1.0, 1.0, 0.5)))
    assert out["new_visits"].squeeze(-1).tolist() == [0, 0]  # a reset pays nothing
    assert _new(visits, (3.0, 3.0, 0.5), (3.0, 3.0, 0.5)) == [27, 0]
