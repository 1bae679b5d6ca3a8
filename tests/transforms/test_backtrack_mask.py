"""BacktrackMask: after a move the way back is masked for one step, a refused move masks
nothing, a dead end keeps its one way out, and partial resets leave the other envs alone."""

from __future__ import annotations

from typing import ClassVar

import pytest
import torch
from _transform_checks import PARALLEL_ONCE, TransformChecks, transformed_env
from tensordict import TensorDict
from torchrl.envs import Compose, ExcludeTransform

import vpp
from vpp.envs import ActionSet
from vpp.transforms import BacktrackMask

TINY = {"world_size": [1.5, 1.5, 1.0], "resolution": 0.05, "num_plants": 1, "wall_margin": 0.1}
NAMES = ActionSet.standard().names


def _pair(**kwargs):
    """The same env with and without the backtrack mask."""
    return (vpp.make_env(num_envs=2, scene=TINY, seed=5, backtrack_mask=flag, **kwargs) for flag in (True, False))


def _step(env, td, name):
    td["action"] = torch.full((env.batch_size[0],), NAMES.index(name))
    return env.step(td)["next"]


def test_the_inverse_of_every_move_is_masked_after_it_and_nothing_else():
    with_mask, plain = _pair()
    inverse = ActionSet.standard().inverse
    td, ref = with_mask.reset(), plain.reset()
    torch.testing.assert_close(td["action_mask"], ref["action_mask"])  # a fresh episode: the env's mask
    for name in ("yaw_left", "pitch_down", "forward", "left", "yaw_right", "down"):
        td, ref = _step(with_mask, td, name), _step(plain, ref, name)
        moved = td["pose_delta"].ne(0).any(-1)
        expected = ref["action_mask"].clone()
        expected[moved, inverse[NAMES.index(name)]] = False
        assert torch.equal(td["action_mask"], expected), name
        assert moved.any(), name  # the check bites


def test_a_refused_move_masks_nothing():
    with_mask, plain = _pair()
    td, ref = with_mask.reset(), plain.reset()
    for _ in range(12):  # up until the ceiling refuses it
        td, ref = _step(with_mask, td, "up"), _step(plain, ref, "up")
    assert td["collision"].all() and (td["pose_delta"] == 0).all()
    assert torch.equal(td["action_mask"], ref["action_mask"])
    assert td["action_mask"][:, NAMES.index("down")].all()  # the way back stays open


def test_a_dead_end_keeps_its_only_way_out():
    mask = BacktrackMask(ActionSet.standard().inverse)
    only_back = torch.zeros(1, 10, dtype=torch.bool)
    only_back[0, NAMES.index("backward")] = True
    step = TensorDict({"action": torch.tensor([NAMES.index("forward")])}, batch_size=[1])
    after = TensorDict({"action_mask": only_back.clone(), "pose_delta": torch.ones(1, 6)}, batch_size=[1])
    assert torch.equal(mask._step(step, after)["action_mask"], only_back)


def test_a_partial_reset_keeps_the_other_envs_masks():
    env, _ = _pair()
    td = _step(env, env.reset(), "yaw_left")
    assert not td["action_mask"][:, NAMES.index("yaw_right")].any()
    td["_reset"] = torch.tensor([[True], [False]])
    out = env.reset(td)
    assert out["action_mask"][0, NAMES.index("yaw_right")]  # a fresh episode: allowed again
    assert not out["action_mask"][1, NAMES.index("yaw_right")]  # still just turned left


def test_it_breaks_a_greedy_two_step_loop():
    """A policy that always prefers to undo its last turn finds nothing after two steps
    unmasked; with the mask it keeps turning and keeps finding cells."""
    found = {}
    for flag, env in zip((True, False), _pair(), strict=True):
        td, new = env.reset(), 0
        preference = ["yaw_left", "yaw_right"]
        for t in range(8):
            allowed = [n for n in preference[t % 2 :] + preference[: t % 2] if td["action_mask"][0, NAMES.index(n)]]
            td = _step(env, td, allowed[0])
            if t >= 2:
                new += int(td["new_free"][0] + td["new_occupied"][0] + td["new_roi"][0])
        found[flag] = new
    assert found[False] == 0 and found[True] > 0


def test_an_env_without_an_action_mask_is_refused():
    with pytest.raises(ValueError, match="writes no action_mask"):
        vpp.make_arm_env(arm={"resolution": 0.02, "image": [32, 24], "action_mask": False}, backtrack_mask=True)


# ---------------------------------------------------------------- TorchRL's per-transform checklist


def _pair_by_hand(batch: tuple[int, ...]) -> tuple[TensorDict, TensorDict]:
    """A step that turned left (its input) and what the env wrote after it, all allowed."""
    step = TensorDict({"action": torch.full(batch, NAMES.index("yaw_left"))}, batch_size=batch)
    after = TensorDict(
        {"action_mask": torch.ones(*batch, 10, dtype=torch.bool), "pose_delta": torch.ones(*batch, 6)},
        batch_size=batch,
    )
    return step, after


class TestBacktrackMaskChecks(TransformChecks):
    """BacktrackMask narrows the env's own action_mask from the step's action, so it works in
    ``_step`` (the action and the next observation together) and in ``_reset``."""

    not_applicable: ClassVar[dict[str, str]] = {
        "test_parallel_trans_env_check": PARALLEL_ONCE,
        "test_trans_parallel_env_check": PARALLEL_ONCE,
        "test_transform_model": "the mask is read by TorchRL's QValueActor and EGreedyModule (action_mask_key), "
        "checked with masked acting in tests/agents",
        "test_transform_rb": "it needs the step's action beside the mask the step produced; a stored "
        "transition's action_mask is already the narrowed one",
        "test_transform_inverse": "it narrows an observation only: no in_keys_inv, nothing to invert",
    }

    @classmethod
    def make_transform(cls, geometry):
        return BacktrackMask(ActionSet.standard().inverse)

    def test_transform_no_env(self):
        """The same step by hand for a flat batch (2,) and a nested one (2, 1), as a
        SerialEnv of P3D envs has: yaw_right is cleared, nothing else."""
        for batch in ((2,), (2, 1)):
            out = self.make_transform(None)._step(*_pair_by_hand(batch))["action_mask"]
            assert out.shape == (*batch, 10)
            flat = out.reshape(-1, 10)
            assert not flat[:, NAMES.index("yaw_right")].any() and flat.sum(-1).eq(9).all()

    def test_transform_compose(self):
        """Before a transform that drops the pose change it read."""
        out = Compose(self.make_transform(None), ExcludeTransform("pose_delta"))._step(*_pair_by_hand((2,)))
        assert out["action_mask"].sum(-1).eq(9).all() and not out["action_mask"][:, NAMES.index("yaw_right")].any()
        assert "pose_delta" not in out

    def test_transform_env(self):
        env = transformed_env(type(self), num_envs=2)
        td = env.reset()
        assert torch.equal(td["action_mask"], env.base_env.executable_actions())  # a reset: the env's mask
        td = _step(env, td, "yaw_left")
        assert not td["action_mask"][:, NAMES.index("yaw_right")].any()
        assert torch.equal(td["action_mask"] | _one_hot("yaw_right", 2), env.base_env.executable_actions())


def _one_hot(name: str, batch: int) -> torch.Tensor:
    out = torch.zeros(batch, 10, dtype=torch.bool)
    out[:, NAMES.index(name)] = True
    return out
