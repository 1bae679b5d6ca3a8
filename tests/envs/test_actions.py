"""Actions move and turn the camera as documented in vpp.envs.actions."""

from __future__ import annotations

import math

import pytest
import torch

from vpp.envs import ActionSet
from vpp.sensor import rotation_from_ypr

ACTIONS = ActionSet.standard(move_step=0.2, turn_step_deg=15.0, pitch_limit_deg=60.0)


def _pose(yaw=0.0, pitch=0.0, roll=0.0, xyz=(1.0, 1.0, 0.5)):
    return torch.tensor([[*xyz, yaw, pitch, roll]], dtype=torch.float64)


@pytest.mark.parametrize(
    ("name", "axis", "sign"),
    [("forward", 0, 1), ("backward", 0, -1), ("left", 1, 1), ("right", 1, -1), ("up", 2, 1), ("down", 2, -1)],
)
def test_moves_follow_the_camera_axes(name, axis, sign):
    pose = _pose(yaw=0.7, pitch=0.3, roll=0.1)
    after = ACTIONS.apply(pose, torch.tensor([ACTIONS.names.index(name)]))
    expected = rotation_from_ypr(pose[:, 3:])[0, :, axis] * 0.2 * sign
    torch.testing.assert_close(after[0, :3] - pose[0, :3], expected)
    torch.testing.assert_close(after[0, 3:], pose[0, 3:])  # a move does not turn


def test_forward_at_yaw_90_goes_along_world_y():
    after = ACTIONS.apply(_pose(yaw=math.pi / 2), torch.tensor([0]))
    torch.testing.assert_close(after[0, :3], torch.tensor([1.0, 1.2, 0.5], dtype=torch.float64))


@pytest.mark.parametrize(
    ("name", "index", "delta"),
    [("yaw_left", 3, 15.0), ("yaw_right", 3, -15.0), ("pitch_down", 4, 15.0), ("pitch_up", 4, -15.0)],
)
def test_turns_change_one_angle(name, index, delta):
    pose = _pose(yaw=0.2, pitch=0.1)
    after = ACTIONS.apply(pose, torch.tensor([ACTIONS.names.index(name)]))
    change = after - pose
    assert change[0, index] == pytest.approx(math.radians(delta))
    assert torch.count_nonzero(change) == 1


def test_pitch_down_looks_down():
    after = ACTIONS.apply(_pose(), torch.tensor([ACTIONS.names.index("pitch_down")]))
    view = rotation_from_ypr(after[:, 3:])[0, :, 0]
    assert view[2] < 0


def test_pitch_is_clamped_and_yaw_wraps():
    pose = _pose(yaw=math.pi - 0.1, pitch=math.radians(55))
    down = ACTIONS.apply(pose, torch.tensor([ACTIONS.names.index("pitch_down")]))
    assert down[0, 4] == pytest.approx(math.radians(60))
    left = ACTIONS.apply(pose, torch.tensor([ACTIONS.names.index("yaw_left")]))
    assert left[0, 3] == pytest.approx(-math.pi - 0.1 + math.radians(15))


def test_pose_delta_is_in_step_units_in_the_heading_frame():
    pose = _pose(yaw=math.pi / 2)
    forward = ACTIONS.apply(pose, torch.tensor([0]))
    torch.testing.assert_close(ACTIONS.pose_delta(pose, forward)[0], torch.tensor([1.0, 0, 0, 0, 0, 0]).double())
    left = ACTIONS.apply(pose, torch.tensor([ACTIONS.names.index("yaw_left")]))
    torch.testing.assert_close(ACTIONS.pose_delta(pose, left)[0], torch.tensor([0, 0, 0, 1.0, 0, 0]).double())
    # across the wrap at pi the change is still one step
    edge = _pose(yaw=math.pi - 0.05)
    turned = ACTIONS.apply(edge, torch.tensor([ACTIONS.names.index("yaw_left")]))
    assert ACTIONS.pose_delta(edge, turned)[0, 3] == pytest.approx(1.0)


def test_roll_variant_and_step_sizes():
    actions = ActionSet.standard(move_step=0.02, turn_step_deg=20.0, roll=True)
    assert len(actions) == 12 and actions.names[10:] == ["roll_left", "roll_right"]
    after = actions.apply(_pose(), torch.tensor([0, 11]).clamp(max=11)[:1])
    assert after[0, 0] - 1.0 == pytest.approx(0.02)
    rolled = actions.apply(_pose(), torch.tensor([11]))
    assert rolled[0, 5] == pytest.approx(math.radians(20))


def test_bad_actions_and_settings_are_refused():
    with pytest.raises(ValueError, match="action ids"):
        ACTIONS.apply(_pose(), torch.tensor([10]))
    with pytest.raises(ValueError, match="pitch_limit_deg"):
        ActionSet.standard(pitch_limit_deg=90)
    with pytest.raises(ValueError, match="move_step"):
        ActionSet.standard(move_step=0)
