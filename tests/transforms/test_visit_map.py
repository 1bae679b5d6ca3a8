"""VisitMap: 3 x 3 x 3 blocks of 16^3 cells around the camera, counted when new."""

from __future__ import annotations

from typing import ClassVar

import torch
from _transform_checks import PARALLEL_ONCE, TransformChecks, base_env, geometry
from tensordict import TensorDict
from torchrl.envs import Compose, TransformedEnv

from vpp.transforms import ExplorationReward, VisitMap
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


# ---------------------------------------------------------------- TorchRL's per-transform checklist


def _poses(*positions) -> torch.Tensor:
    pose = torch.zeros(len(positions), 6)
    pose[:, :3] = torch.tensor(positions)
    return pose


class TestVisitMapChecks(TransformChecks):
    """VisitMap is stateful: it remembers, per env, the blocks visited this episode."""

    not_applicable: ClassVar[dict[str, str]] = {
        "test_parallel_trans_env_check": PARALLEL_ONCE,
        "test_trans_parallel_env_check": PARALLEL_ONCE,
        "test_transform_model": "new_visits is a reward input: no network reads it",
        "test_transform_rb": "it counts against each env's episode so far, which sampled transitions do not carry",
        "test_transform_inverse": "it writes an observation only: no in_keys_inv, nothing to invert",
    }

    @classmethod
    def make_transform(cls, geometry):
        return VisitMap(geometry, block_cells=4)  # blocks of 0.2 m: 8 x 8 x 5 in the tiny world

    def test_transform_no_env(self):
        """The same walk counted for a flat batch (2,) and a nested one (2, 1), as a
        SerialEnv of P3D envs has: the same counts, in the batch's shape."""
        start = _poses((0.75, 0.75, 0.5), (0.75, 0.75, 0.5))
        walk = [start, _poses((0.97, 0.75, 0.5), (0.75, 0.75, 0.5)), start]
        flat, nested = self.make_transform(geometry()), self.make_transform(geometry())
        for pose, expected in zip(walk, ([27, 27], [9, 0], [0, 0]), strict=True):
            counts = flat(TensorDict({"pose": pose}, batch_size=[2]))["new_visits"]
            assert counts.squeeze(-1).tolist() == expected  # first all 27, then a new 3 x 3 slab, then none
            deep = nested(TensorDict({"pose": pose.unsqueeze(1)}, batch_size=[2, 1]))["new_visits"]
            assert deep.shape == (2, 1, 1) and torch.equal(deep, counts.unsqueeze(1))

    def test_transform_compose(self):
        reward = Compose(self.make_transform(geometry()), ExplorationReward({"visit": 100.0, "step": -1.0}))
        first = reward(TensorDict({"pose": _poses((0.75, 0.75, 0.5))}, batch_size=[1]))
        again = reward(TensorDict({"pose": _poses((0.75, 0.75, 0.5))}, batch_size=[1]))
        assert first["reward"].item() == 100.0 * 27 - 1 and again["reward"].item() == -1.0

    def test_transform_env(self):
        """A reset pays nothing; each step counts what a fresh VisitMap fed the same poses counts."""
        env = TransformedEnv(base_env(2), self.make_transform(geometry()))
        by_hand = self.make_transform(geometry())
        torch.manual_seed(0)
        td = env.reset()
        assert td["new_visits"].squeeze(-1).tolist() == [0, 0]
        by_hand(td.select("pose"))  # the start marks its blocks
        counted = []
        for _ in range(6):
            td = env.rand_step(td)
            expected = by_hand(td["next"].select("pose"))["new_visits"]
            assert torch.equal(td["next", "new_visits"], expected)
            counted.append(expected)
            td = td["next"]
        assert torch.cat(counted).sum() > 0  # the walk found new blocks, so the check bites
