"""Forbid undoing the last move: the action mask without the way back.

In a static scene with a deterministic camera, the inverse of the move just made
(``backward`` after ``forward``, ``yaw_right`` after ``yaw_left``) returns the camera to a
pose whose view it has already taken: that step can find nothing. A greedy Q-network
still chooses it, and then its inverse again: the greedy policy of a 60,000-frame
``experiment=fast`` run spent whole episodes in such two-step loops (``down``/``up``,
``pitch_down``/``pitch_up``, ``yaw_left``/``yaw_right``), at Q-values above those of the
states it learned in. :class:`BacktrackMask` removes that action from the env's
``action_mask`` for the next step, after every step that changed the pose, unless it is
the only action left. It is not in the paper (nor is the action mask).

>>> import torch, vpp
>>> env = vpp.make_env(num_envs=1, scene={"world_size": [1.5, 1.5, 1.0], "resolution": 0.05, "num_plants": 1},
...                    backtrack_mask=True)
>>> names = env.base_env.actions.names
>>> td = env.reset()
>>> td["action"] = torch.tensor([names.index("yaw_left")])
>>> mask = env.step(td)["next", "action_mask"][0]
>>> bool(mask[names.index("yaw_right")]), bool(mask[names.index("yaw_left")])  # no way back
(False, True)
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.envs import Transform

__all__ = ["BacktrackMask"]


class BacktrackMask(Transform):
    """Clears, in ``mask_key``, the inverse of the action just taken when it moved the camera.

    Args:
        inverse: per action id, the id of its inverse or ``None``
            (:attr:`vpp.envs.ActionSet.inverse`).
        action_key: the action the step took (integer ids).
        mask_key: the env's action mask ``(*batch, A)`` bool, changed in place of the env's.
        moved_key: the step's pose change ``(*batch, 6)``: all zero when the move was refused
            (then nothing is masked, the pose being the one before).
    """

    def __init__(
        self,
        inverse: Sequence[int | None],
        action_key: NestedKey = "action",
        mask_key: NestedKey = "action_mask",
        moved_key: NestedKey = "pose_delta",
    ) -> None:
        super().__init__(in_keys=[mask_key, moved_key], out_keys=[mask_key])
        self.action_key = action_key
        self.inverse = torch.tensor([-1 if i is None else int(i) for i in inverse], dtype=torch.long)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        mask_key, moved_key = self.in_keys
        mask = next_tensordict.get(mask_key)
        action = tensordict.get(self.action_key).reshape(-1).to(torch.long)
        flat = mask.reshape(-1, mask.shape[-1]).clone()
        if flat.shape[-1] != self.inverse.numel():
            raise ValueError(
                f"BacktrackMask: {mask_key!r} has {flat.shape[-1]} actions, its inverse list {self.inverse.numel()}"
            )
        moved = next_tensordict.get(moved_key).reshape(flat.shape[0], -1).ne(0).any(-1)
        back = self.inverse.to(flat.device)[action.to(flat.device)]
        rows = torch.nonzero(moved & (back >= 0)).squeeze(-1)
        flat[rows, back[rows]] = False
        # A dead end whose only way out is back: keep the env's own mask there.
        stuck = ~flat.any(-1)
        flat[stuck] = mask.reshape(flat.shape)[stuck]
        next_tensordict.set(mask_key, flat.reshape(mask.shape))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        """A fresh episode starts with the env's mask; a partial reset keeps the others' masks."""
        mask_key = self.in_keys[0]
        reset = None if tensordict is None else tensordict.get("_reset", None)
        before = None if tensordict is None else tensordict.get(mask_key, None)
        if reset is not None and before is not None:
            fresh = tensordict_reset.get(mask_key)
            keep = ~reset.reshape(*fresh.shape[:-1], 1).to(fresh.device)
            tensordict_reset.set(mask_key, torch.where(keep, before.to(fresh.device), fresh))
        return tensordict_reset
