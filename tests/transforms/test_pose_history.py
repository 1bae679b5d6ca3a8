"""PoseHistory pads with zeros after a reset and shifts one frame per step."""

from __future__ import annotations

from typing import ClassVar

import pytest
import torch
from _transform_checks import PARALLEL_ONCE, TransformChecks, base_env
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs import Compose, ExcludeTransform, StepCounter, TransformedEnv

from vpp.envs import P3DEnv
from vpp.scene import SceneConfig
from vpp.transforms import AbsolutePose, PoseHistory

TINY = SceneConfig(world_size=(1.2, 1.2, 0.8), resolution=0.04, num_plants=1, wall_margin=0.1, plant_variants=2)


def _env(batch=2, length=3):
    return TransformedEnv(P3DEnv(num_envs=batch, scene=TINY, seed=4), PoseHistory(length=length))


def test_partial_reset_clears_only_that_env():
    torch.manual_seed(0)  # the random actions of rollout()
    env = _env()
    td = env.rollout(4, break_when_any_done=False)
    last = td[:, -1]["next"].clone()
    assert last["pose_history"].abs().sum(dim=(-1, -2)).gt(0).all()
    last["_reset"] = torch.tensor([[True], [False]])
    out = env.reset(last)
    assert (out["pose_history"][0] == 0).all()
    torch.testing.assert_close(out["pose_history"][1], last["pose_history"][1])


def _absolute_env(batch=2, length=3):
    base = P3DEnv(num_envs=batch, scene=TINY, seed=4)
    lower, upper = base.workspace
    absolute = AbsolutePose(pitch_limit=base.actions.pitch_limit, height=(float(lower[2]), float(upper[2])))
    return TransformedEnv(base, PoseHistory(length=length, absolute=absolute)), absolute


def test_absolute_pose_frames_hold_the_pose_delta_then_scaled_pitch_and_height():
    env, absolute = _absolute_env()
    pitch_down, down = (env.base_env.actions.names.index(n) for n in ("pitch_down", "down"))
    # pitch down past the clamp (60 deg in 15 deg turns), then sink: the history forgets the
    # pitch turns after 3 steps, the absolute entries keep the pitch at its limit
    actions = [pitch_down] * 5 + [down] * 4
    td = env.reset()
    frames, poses, deltas = [td["pose_history"][:, -1]], [td["pose"]], [td["pose_delta"]]
    for action in actions:
        td["action"] = torch.full((2,), action)
        td = env.step(td)["next"]
        frames.append(td["pose_history"][:, -1])
        poses.append(td["pose"])
        deltas.append(td["pose_delta"])
    assert td["pose_history"].shape == (2, 3, 8)
    limit, (low, high) = absolute.pitch_limit, absolute.height
    for frame, pose, delta in zip(frames, poses, deltas, strict=True):
        torch.testing.assert_close(frame[:, :6], delta)
        torch.testing.assert_close(frame[:, 6], pose[:, 4] / limit)
        torch.testing.assert_close(frame[:, 7], 2 * (pose[:, 2] - low) / (high - low) - 1)
    assert torch.allclose(frames[-1][:, 6], torch.ones(2))  # at the pitch clamp: exactly 1
    assert (td["pose_history"][:, :, 6] == 1).all()  # every kept frame says so, no turn among them
    assert (td["pose_history"][:, :, 4] == 0).all()  # while the relative moves no longer show it
    assert frames[-1][:, 7].le(frames[5][:, 7]).all()  # the descent (where not refused) shows in the height
    assert frames[-1][:, 7].lt(frames[5][:, 7]).any()
    assert td["pose_history"][..., 6:].abs().le(1 + 1e-6).all()


def test_absolute_pose_history_pads_with_zero_frames_after_a_reset():
    env, _ = _absolute_env()
    history = env.reset()["pose_history"]
    assert (history[:, :-1] == 0).all()
    assert history[:, -1, 6:].abs().sum() > 0  # the start height is known at once


def test_absolute_pose_needs_ranges():
    with pytest.raises(ValueError, match="pitch_limit"):
        AbsolutePose(pitch_limit=0.0, height=(0.0, 1.0))
    with pytest.raises(ValueError, match="high > low"):
        AbsolutePose(pitch_limit=1.0, height=(1.0, 1.0))


def test_length_must_be_positive():
    with pytest.raises(ValueError, match="length"):
        PoseHistory(length=0)


# ---------------------------------------------------------------- TorchRL's per-transform checklist


def _trajectory(done_at: int | None = None, steps: int = 5) -> TensorDict:
    """One trajectory ``(1, T)`` by hand: step t's ``pose_delta`` is ``t + 1`` in every entry;
    the episode ends after step ``done_at``."""
    delta = torch.arange(1, steps + 1, dtype=torch.float32)[:, None].expand(steps, 6).unsqueeze(0)
    done = torch.zeros(1, steps, 1, dtype=torch.bool)
    if done_at is not None:
        done[0, done_at] = True
    td = TensorDict({"pose_delta": delta, "next": {"done": done}}, batch_size=[1, steps])
    return td.refine_names(None, "time")  # CatFrames unfolds the last dim: say it is time


#: The history (first entry of each frame) of :func:`_trajectory` with ``done_at=2``, length 3:
#: oldest first, zeros before an episode's first step.
EXPECTED = [[0, 0, 1], [0, 1, 2], [1, 2, 3], [0, 0, 4], [0, 4, 5]]


def _rollouts(steps: int = 8) -> tuple[TensorDict, TensorDict]:
    """The same random walk (two envs, episodes of 4 steps) with PoseHistory and without."""
    out = []
    for history in (True, False):
        torch.manual_seed(0)  # the random actions of rollout()
        transforms = [ExcludeTransform("belief"), *([PoseHistory(3)] if history else []), StepCounter(4)]
        env = TransformedEnv(base_env(2, seed=3), Compose(*transforms))
        out.append(env.rollout(steps, break_when_any_done=False))
    return out[0], out[1]


class TestPoseHistoryChecks(TransformChecks):
    """PoseHistory is TorchRL's CatFrames behind an UnsqueezeTransform: online it keeps the
    frames itself; offline (no env) it rebuilds them from a trajectory ``(..., T)`` whose
    ``("next", "done")`` marks where episodes end (CatFrames' own requirement)."""

    not_applicable: ClassVar[dict[str, str]] = {
        "test_parallel_trans_env_check": PARALLEL_ONCE,
        "test_transform_model": "the T-module reads pose_history as a plain tensor (tests/models): "
        "a model sees nothing the no-env and replay-buffer checks do not",
        "test_transform_inverse": "the history is an observation: its UnsqueezeTransform and CatFrames "
        "have no in_keys_inv, nothing to invert",
    }

    @classmethod
    def make_transform(cls, geometry):
        return PoseHistory(length=3)

    def test_transform_no_env(self):
        out = PoseHistory(length=3)(_trajectory(done_at=2))
        assert out["pose_history"].shape == (1, 5, 3, 6)
        assert out["pose_history"][0, :, :, 0].tolist() == EXPECTED
        assert (out["pose_history"] == out["pose_history"][..., :1]).all()  # every entry of a frame moved along
        assert "_pose_delta_frame" not in out  # its working key is dropped

    def test_transform_compose(self):
        out = Compose(PoseHistory(length=3), ExcludeTransform("pose_delta"))(_trajectory(done_at=2))
        assert out["pose_history"][0, :, :, 0].tolist() == EXPECTED
        assert "pose_delta" not in out

    def test_transform_env(self):
        torch.manual_seed(0)
        env = _env()
        td = env.rollout(5, break_when_any_done=False)
        history, delta = td["next", "pose_history"], td["next", "pose_delta"]
        assert history.shape == (2, 5, 3, 6)
        assert (td["pose_history"][:, 0] == 0).all()  # the reset: all zero
        for t in range(5):
            torch.testing.assert_close(history[:, t, -1], delta[:, t])  # newest last
            if t >= 1:
                torch.testing.assert_close(history[:, t, :-1], history[:, t - 1, 1:])  # shifted by one
        torch.testing.assert_close(history[:, 0, :-1], torch.zeros(2, 2, 6))  # padding before the first step
        assert delta.abs().sum() > 0

    def test_transform_rb(self):
        """A buffer of whole trajectories without the history rebuilds it at sampling time,
        episode ends included: the one the env made online."""
        online, raw = _rollouts()
        assert torch.equal(online["next", "pose_delta"], raw["next", "pose_delta"])  # the same walk
        assert raw["next", "truncated"].any()  # episodes end inside the trajectories, so resets are checked
        buffer = ReplayBuffer(storage=LazyTensorStorage(2), transform=PoseHistory(length=3))
        buffer.extend(raw)
        sample, info = buffer.sample(2, return_info=True)
        assert sample["pose_history"].shape == (2, 8, 3, 6)
        assert torch.equal(sample["pose_history"], online["pose_history"][info["index"]])
