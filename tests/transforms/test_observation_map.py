"""The egocentric spherical observation map on hand-built worlds."""

from __future__ import annotations

import math
from functools import partial
from typing import ClassVar

import pytest
import torch
from _transform_checks import TransformChecks, base_env, geometry, parallel_env
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Composite, LazyTensorStorage, ReplayBuffer
from torchrl.envs import Compose, ExcludeTransform, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from vpp.models import OModule
from vpp.transforms import ObservationMap, shares_from_counts, sphere_directions
from vpp.world import BeliefMap, GridGeometry, Label
from vpp.world.belief import CODE_ZERO, KNOWN_BIT

GEOMETRY = GridGeometry((0.0, 0.0, 0.0), 0.05, (40, 40, 20))  # 2 m x 2 m x 1 m
W, H, D, DIST = 36, 18, 5, 2.0
CENTRE = (1.003, 1.002, 0.501)  # near the middle of the grid, off the cell faces (no ties)


def _belief(labels: torch.Tensor, known: bool = True) -> BeliefMap:
    """An ideal belief of ``labels`` ``(B, X, Y, Z)``, every cell known (or none)."""
    belief = BeliefMap(GEOMETRY, batch_size=labels.shape[0])
    belief.reset(labels)
    if known:
        belief.world[:, : GEOMETRY.num_cells] |= KNOWN_BIT
    return belief


def _free(batch: int = 1) -> torch.Tensor:
    return torch.full((batch, *GEOMETRY.shape), int(Label.FREE), dtype=torch.uint8)


def _pose(*rows: tuple[float, ...]) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.float32)


def _map(belief: BeliefMap, pose: torch.Tensor, **kwargs) -> torch.Tensor:
    transform = ObservationMap(GEOMETRY, azimuth_bins=W, polar_bins=H, segments=D, max_distance=DIST, **kwargs)
    td = TensorDict({"pose": pose, "belief": {"world": belief.world}}, batch_size=[pose.shape[0]])
    return transform(td)["observation_map"]


def _segments(obs: torch.Tensor) -> torch.Tensor:
    """``(B, 4D, H, W)`` as ``(B, D, 4, H, W)``."""
    return obs.reshape(obs.shape[0], D, 4, H, W)


def test_sphere_directions_layout():
    dirs = sphere_directions(W, H, "cpu", torch.float64).reshape(H, W, 3)
    torch.testing.assert_close(dirs.norm(dim=-1), torch.ones(H, W, dtype=torch.float64))
    assert dirs[0, :, 2].min() > 0.99 and dirs[-1, :, 2].max() < -0.99  # row 0 up, last row down
    ahead = dirs[H // 2 - 1 : H // 2 + 1, 0]
    assert (ahead[:, 0] > 0.99).all() and ahead[:, 1].abs().max() < 1e-12  # column 0 straight ahead
    assert dirs[H // 2, W // 4, 1] > 0.99  # a quarter turn on: the left (+y)


def test_roi_wall_straight_ahead():
    labels = _free()
    # A one-cell-thick ROI wall at x = 1.5 m (~0.5 m ahead), 0.1 m wide and high around the camera's axis.
    labels[0, 30, 19:21, 9:11] = Label.ROI
    obs = _segments(_map(_belief(labels), _pose((*CENTRE, 0.0, 0.0, 0.0))))
    roi = obs[0, :, Label.ROI]  # (D, H, W)
    seg = math.floor(0.5 / (DIST / D))
    assert (roi[seg, H // 2 - 1 : H // 2 + 1, 0] > 0).all()
    roi[seg, H // 2 - 1 : H // 2 + 1, 0] = 0
    assert roi.abs().sum() == 0  # nowhere else: no other column, row or segment


def test_free_world_is_free_everywhere_inside_the_grid():
    obs = _segments(_map(_belief(_free()), _pose((*CENTRE, 0.3, 0.0, 0.0))))[0]
    total = obs.sum(dim=1)  # (D, H, W)
    assert torch.all(((total - 1).abs() < 1e-6) | (total == 0))
    torch.testing.assert_close(obs[:, Label.FREE], total)
    # The nearest wall of the box is 0.5 m away: segment 0 (0 .. 0.4 m) is inside for every direction,
    # up and down rows included.
    assert torch.equal(obs[0, Label.FREE], torch.ones(H, W))
    # Straight up leaves the box at ~0.5 m: segment 1 partly inside, segments 2 .. 4 wholly outside.
    assert (obs[1, Label.FREE, 0] == 1).all() and obs[2:, :, 0].abs().sum() == 0
    # Horizontal rays reach the side walls at 1 m or more: segments 0 .. 2 inside.
    assert (obs[:3, Label.FREE, H // 2] == 1).all()


def test_unknown_cells_are_class_zero():
    obs = _segments(_map(_belief(_free(), known=False), _pose((*CENTRE, 0.0, 0.0, 0.0))))[0]
    assert torch.equal(obs[0, Label.UNKNOWN], torch.ones(H, W))
    assert obs[:, 1:].abs().sum() == 0


def test_outside_the_grid_is_all_zeros():
    # Outside the box, looking out: half the sphere sees the grid, but no segment of a ray pointing away.
    obs = _segments(_map(_belief(_free()), _pose((-0.3, 1.0, 0.5, math.pi, 0.0, 0.0))))[0]
    assert obs[:, :, :, 0].abs().sum() == 0  # column 0 looks along -x, away from the grid
    assert obs[:, :, H // 2, W // 2].sum() > 0  # column W/2 looks back at it


def _random_world(seed: int, batch: int = 1) -> BeliefMap:
    gen = torch.Generator().manual_seed(seed)
    labels = torch.randint(1, 4, (batch, *GEOMETRY.shape), generator=gen).to(torch.uint8)
    belief = _belief(labels, known=False)
    known = torch.rand(batch, GEOMETRY.num_cells, generator=gen) < 0.7
    belief.world[:, : GEOMETRY.num_cells][known] |= KNOWN_BIT
    return belief


def test_yaw_by_one_cell_rolls_the_map():
    belief = _random_world(0)
    step = 2 * math.pi / W
    base = _map(belief, _pose((*CENTRE, 0.0, 0.0, 0.0)))
    left = _map(belief, _pose((*CENTRE, step, 0.0, 0.0)))
    right = _map(belief, _pose((*CENTRE, -step, 0.0, 0.0)))
    assert not torch.equal(base, left)
    # Turning left by one cell: new column k looks where old column k + 1 looked.
    assert torch.equal(left, torch.roll(base, shifts=-1, dims=-1))
    assert torch.equal(right, torch.roll(base, shifts=1, dims=-1))
    five = _map(belief, _pose((*CENTRE, 5 * step, 0.0, 0.0)))
    assert torch.equal(five, torch.roll(base, shifts=-5, dims=-1))


def test_pitch_and_roll_do_not_turn_the_map():
    belief = _random_world(1)
    level = _map(belief, _pose((*CENTRE, 0.4, 0.0, 0.0)))
    tilted = _map(belief, _pose((*CENTRE, 0.4, 0.5, -0.3)))
    assert torch.equal(level, tilted)


def test_batch_and_probabilistic_belief_agree_with_single_ideal_maps():
    belief = _random_world(2, batch=2)
    poses = _pose((*CENTRE, 0.2, 0.0, 0.0), (0.61, 1.43, 0.27, -1.0, 0.1, 0.0))
    batched = _map(belief, poses)
    for b in range(2):
        one = BeliefMap(GEOMETRY, batch_size=1)
        one.world.copy_(belief.world[b : b + 1])
        assert torch.equal(batched[b : b + 1], _map(one, poses[b : b + 1]))
    # The same labels as probabilistic codes: unknown 0, free below log-odds 0, occupied above, ROI with ROI above.
    n = GEOMETRY.num_cells
    labels = torch.where(belief.world >= KNOWN_BIT, belief.world & 3, torch.zeros_like(belief.world))
    occupancy = torch.tensor([0, CODE_ZERO - 8, CODE_ZERO + 17, CODE_ZERO + 17], dtype=torch.uint8)[labels.long()]
    roi = torch.where(labels == Label.ROI, CODE_ZERO + 17, CODE_ZERO - 8).to(torch.uint8)
    occupancy[:, n:], roi[:, n:] = 0, 0
    transform = ObservationMap(GEOMETRY, azimuth_bins=W, polar_bins=H, segments=D, max_distance=DIST)
    td = TensorDict({"pose": poses, "belief": {"occupancy": occupancy, "roi": roi}}, batch_size=[2])
    assert torch.equal(transform(td)["observation_map"], batched)


def test_spec_matches_output_and_reset_writes_the_map():
    transform = ObservationMap(GEOMETRY, azimuth_bins=W, polar_bins=H, segments=D, max_distance=DIST)
    spec = transform.transform_observation_spec(Composite(shape=(2,)))["observation_map"]
    belief = _random_world(3, batch=2)
    poses = _pose((*CENTRE, 0.0, 0.0, 0.0), (*CENTRE, 1.0, 0.0, 0.0))
    td_reset = TensorDict({"pose": poses, "belief": {"world": belief.world}}, batch_size=[2])
    out = transform._reset(TensorDict({}, batch_size=[2]), td_reset)["observation_map"]
    assert spec.shape == out.shape == (2, 4 * D, H, W) and spec.dtype == out.dtype == torch.float32
    assert spec.is_in(out)
    sums = out.reshape(2, D, 4, H, W).sum(dim=2)
    assert torch.all(((sums - 1).abs() < 1e-6) | (sums == 0))


def test_missing_belief_is_an_error():
    transform = ObservationMap(GEOMETRY)
    with pytest.raises(KeyError, match="belief"):
        transform(TensorDict({"pose": torch.zeros(1, 6)}, batch_size=[1]))


def test_uint8_counts_give_the_float_map_exactly_through_shares_from_counts():
    torch.manual_seed(3)
    labels = torch.randint(0, 4, (2, *GEOMETRY.shape), dtype=torch.uint8)
    belief = _belief(labels)
    belief.world[1, ::3] &= ~KNOWN_BIT  # some unknown cells too
    pose = _pose((1.003, 1.002, 0.501, 0.3, 0.0, 0.0), (0.41, 1.52, 0.33, -2.0, 0.2, 0.0))
    shares = _map(belief, pose)
    counts = _map(belief, pose, dtype="uint8")
    assert counts.dtype == torch.uint8 and counts.shape == shares.shape
    assert int(counts.max()) > 1  # real counts, not shares
    assert torch.equal(shares_from_counts(counts), shares)
    # in bfloat16 directly (the O-module under bf16 autocast): the float32 shares, cast
    assert torch.equal(shares_from_counts(counts, torch.bfloat16), shares.to(torch.bfloat16))


def test_uint8_map_spec_and_a_segment_too_long_for_a_byte_is_refused():
    transform = ObservationMap(GEOMETRY, dtype="uint8")
    spec = transform.transform_observation_spec(Composite(shape=(2,)))["observation_map"]
    assert spec.dtype == torch.uint8 and spec.shape == (2, 20, 18, 36)
    fine = GridGeometry((0.0, 0.0, 0.0), 0.002, (10, 10, 10))
    with pytest.raises(ValueError, match="more than a byte"):
        ObservationMap(fine, segments=2, max_distance=2.0, dtype="uint8")
    with pytest.raises(ValueError, match="dtype"):
        ObservationMap(GEOMETRY, dtype="float16")


# ---------------------------------------------------------------- TorchRL's per-transform checklist


def _small_map(geometry: GridGeometry, dtype: str = "float32") -> ObservationMap:
    """A coarse map (8 x 4 cells, 2 segments): the checks are about wiring, not resolution."""
    return ObservationMap(geometry, azimuth_bins=8, polar_bins=4, segments=2, max_distance=1.0, dtype=dtype)


def _map_in_worker() -> TransformedEnv:
    """A ParallelEnv worker as make_env builds it: the map, then the belief dropped."""
    base = base_env(1)
    return TransformedEnv(base, Compose(_small_map(base.geometry), ExcludeTransform("belief")))


def _storage(belief: BeliefMap) -> dict[str, torch.Tensor]:
    """The belief's storage tensors (copies), as ObservationMap reads them under ``belief``."""
    if belief.mode == "ideal":
        return {"world": belief.world.clone()}
    return {"occupancy": belief.occupancy.clone(), "roi": belief.roi.clone()}


class TestObservationMapChecks(TransformChecks):
    """ObservationMap reads the env's belief by reference (non-tensor data under ``belief``), or
    its storage tensors; where the belief cannot travel by reference the checks say so."""

    not_applicable: ClassVar[dict[str, str]] = {
        "test_trans_parallel_env_check": "a ParallelEnv's workers cannot pass their BeliefMap by reference (and a "
        "stack of them is refused, see test_trans_serial_env_check): the map is made inside each worker "
        "(test_parallel_trans_env_check), as make_env does",
        "test_transform_inverse": "it writes an observation only: no in_keys_inv, nothing to invert",
    }

    @classmethod
    def make_transform(cls, geometry):
        return _small_map(geometry)

    @classmethod
    def companions(cls, geometry):
        # make_env's order: the belief grid must not reach collectors or buffers
        return [ExcludeTransform("belief"), *super().companions(geometry)]

    @pytest.mark.parametrize(("mode", "dtype"), [("ideal", "uint8"), ("probabilistic", "float32")])
    def test_single_trans_env_check_other_beliefs_and_dtypes(self, mode, dtype):
        base = base_env(2, belief_mode=mode)
        check_env_specs(TransformedEnv(base, _small_map(base.geometry, dtype)))

    def test_parallel_trans_env_check(self):
        env = parallel_env(2, _map_in_worker)
        try:
            check_env_specs(env)
            assert "belief" not in env.observation_spec  # the grid stays in the worker
            assert env.observation_spec["observation_map"].shape == (2, 1, 8, 4, 8)
        finally:
            env.close()

    def test_trans_serial_env_check(self):
        """Refused, not supported: a SerialEnv of P3D envs hands out a stack of the workers'
        beliefs, one BeliefMap each, which ObservationMap does not read; it goes inside each
        env instead (test_serial_trans_env_check)."""
        env = TransformedEnv(SerialEnv(2, partial(base_env, 1)), _small_map(geometry()))
        try:
            with pytest.raises(KeyError, match="no belief under 'belief'"):
                env.reset()
        finally:
            env.close()

    def test_transform_no_env(self):
        base = base_env(2)
        start = base.reset()
        transform = self.make_transform(base.geometry)
        by_reference = TensorDict({"pose": start["pose"]}, batch_size=[2])
        by_reference.set_non_tensor("belief", base.belief)
        out = transform(by_reference)["observation_map"]
        spec = transform.transform_observation_spec(Composite(shape=(2,)))["observation_map"]
        assert spec.is_in(out) and out.sum() > 0
        # the storage tensors give the same map, and so does a nested batch (2, 1) of them
        stored = TensorDict({"pose": start["pose"], "belief": _storage(base.belief)}, batch_size=[2])
        assert torch.equal(transform(stored)["observation_map"], out)
        nested = stored.unsqueeze(1)
        assert torch.equal(transform(nested)["observation_map"], out.unsqueeze(1))

    def test_transform_compose(self):
        base = base_env(2)
        start = base.reset()
        td = TensorDict({"pose": start["pose"]}, batch_size=[2])
        td.set_non_tensor("belief", base.belief)
        alone = self.make_transform(base.geometry)(td.clone())["observation_map"]
        out = Compose(self.make_transform(base.geometry), ExcludeTransform("belief"))(td)
        assert torch.equal(out["observation_map"], alone)
        assert "belief" not in out

    @pytest.mark.parametrize("mode", ["ideal", "probabilistic"])
    def test_transform_env(self, mode):
        env = TransformedEnv(base_env(2, belief_mode=mode), self.make_transform(geometry()))
        transform = self.make_transform(geometry())

        def by_hand(pose: torch.Tensor) -> torch.Tensor:
            belief = env.base_env.belief  # the belief as it is now, through its storage tensors
            return transform(TensorDict({"pose": pose, "belief": _storage(belief)}, batch_size=[2]))["observation_map"]

        td = env.reset()
        assert torch.equal(td["observation_map"], by_hand(td["pose"]))  # the reset's first frame
        for _ in range(2):
            td = env.rand_step(td)
            assert torch.equal(td["next", "observation_map"], by_hand(td["next", "pose"]))  # after the move
            td = td["next"]

    def test_transform_model(self):
        """Before the Q-network's O-module: the uint8 counts map and the float32 shares map
        give it the same features, bit for bit."""
        base = base_env(2)
        start = base.reset()
        td = TensorDict({"pose": start["pose"]}, batch_size=[2])
        td.set_non_tensor("belief", base.belief)
        torch.manual_seed(0)
        reader = TensorDictModule(OModule((8, 4, 8), fc=(16,)), in_keys=["observation_map"], out_keys=["features"])
        shares = nn.Sequential(_small_map(base.geometry), reader)(td.clone())["features"]
        counts = nn.Sequential(_small_map(base.geometry, "uint8"), reader)(td.clone())["features"]
        assert shares.shape == (2, 16) and torch.equal(shares, counts)

    def test_transform_rb(self):
        """A buffer of poses and belief snapshots (storage tensors: a BeliefMap by reference
        would change under it) makes the map at sampling time: the one the env made."""
        env = TransformedEnv(base_env(2), self.make_transform(geometry()))
        td, rows = env.reset(), []
        for _ in range(3):
            belief = _storage(env.base_env.belief)
            rows.append(TensorDict({"pose": td["pose"], "belief": belief, "online": td["observation_map"]}, [2]))
            td = env.rand_step(td)["next"]
        buffer = ReplayBuffer(storage=LazyTensorStorage(6), transform=self.make_transform(geometry()))
        buffer.extend(torch.cat(rows))
        sample = buffer.sample(4)
        assert sample["observation_map"].shape == (4, 8, 4, 8)
        assert torch.equal(sample["observation_map"], sample["online"])
