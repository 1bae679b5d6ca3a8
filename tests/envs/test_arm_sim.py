"""ArmSim's frame conventions: the camera's yaw-pitch-roll, PyBullet's quaternions, the tool
offset and the rays, against :mod:`vpp.sensor.camera` and PyBullet's own conversions."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest
import torch
from scipy.spatial.transform import Rotation

from vpp.envs.arm import ArmConfig
from vpp.envs.arm_sim import _TOOL_LINK, ArmSim, _orientation, _ypr, camera_rotation
from vpp.scene.layout import place_plants
from vpp.sensor.camera import rotation_from_ypr, world_rays

CAMERA = ArmConfig(image=(8, 6)).camera  # ~9 degrees between neighbouring rays
#: Camera poses (metres, degrees) the arm reaches from its home joints, rolled and pitched up
#: to about +-80 degrees.
POSES = [
    (1.4, 1.1, 0.9, 0.0, 17.0, 0.0),
    (1.4, 1.1, 0.9, 25.0, 30.0, 20.0),
    (1.4, 1.1, 0.9, -30.0, -20.0, -25.0),
    (1.4, 1.1, 0.9, 10.0, 80.0, 0.0),
    (1.4, 1.1, 0.9, 170.0, -78.0, 15.0),
    (1.4, 1.1, 0.9, 60.0, 10.0, 90.0),
    (1.45, 0.9, 1.0, 0.0, 17.0, 180.0),
]


def _pose(row) -> np.ndarray:
    return np.array([*row[:3], *(math.radians(v) for v in row[3:])])


def _random_ypr(n: int, seed: int = 0) -> np.ndarray:
    """Yaw and roll anywhere, pitch within +-89 degrees, a quarter of it within +-(79, 81)."""
    rng = np.random.default_rng(seed)
    ypr = np.stack(
        [
            rng.uniform(-math.pi, math.pi, n),
            rng.uniform(-1.0, 1.0, n) * math.radians(89),
            rng.uniform(-math.pi, math.pi, n),
        ],
        axis=1,
    )
    near = slice(0, n // 4)
    ypr[near, 1] = rng.choice([-1.0, 1.0], n // 4) * np.radians(rng.uniform(79.0, 81.0, n // 4))
    return ypr


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees((Rotation.from_matrix(a).inv() * Rotation.from_matrix(b)).magnitude()))


def test_the_sims_rotations_are_the_cameras():
    ypr = _random_ypr(2000)
    expected = rotation_from_ypr(torch.from_numpy(ypr)).numpy()
    # R = Rz(yaw) Ry(pitch) Rx(roll): scipy's intrinsic "ZYX"
    np.testing.assert_allclose(Rotation.from_euler("ZYX", ypr).as_matrix(), expected, rtol=0, atol=1e-14)
    for angles, matrix in zip(ypr[:200], expected[:200], strict=True):
        np.testing.assert_allclose(camera_rotation(angles), matrix, rtol=0, atol=1e-15)
        np.testing.assert_allclose(_orientation(angles).as_matrix(), matrix, rtol=0, atol=1e-14)
        np.testing.assert_allclose(_ypr(_orientation(angles)), angles, rtol=0, atol=1e-12)  # the inverse


def test_pybullet_quaternions_are_scipys_order():
    """PyBullet's ``[x, y, z, w]`` is scipy's ``as_quat()`` (scalar last)."""
    rotations = Rotation.from_euler("ZYX", _random_ypr(200, seed=1))
    for rotation in rotations:
        matrix = np.array(pybullet.getMatrixFromQuaternion(rotation.as_quat().tolist())).reshape(3, 3)
        np.testing.assert_allclose(matrix, rotation.as_matrix(), rtol=0, atol=1e-14)
    roll_pitch_yaw = [0.3, -0.7, 1.1]  # PyBullet's Euler order: extrinsic x, y, z
    quaternion = pybullet.getQuaternionFromEuler(roll_pitch_yaw)
    expected = Rotation.from_euler("ZYX", roll_pitch_yaw[::-1]).as_quat()
    assert np.abs(np.abs(np.dot(quaternion, expected)) - 1) < 1e-12


@pytest.fixture(scope="module")
def sim():
    sim = ArmSim(place_plants((2.0, 2.0, 1.4), 0.04, []), CAMERA, base=(1.0, 1.0, 0.4), control="teleport")
    yield sim
    sim.close()


@pytest.mark.parametrize("row", POSES)
def test_a_pose_set_through_the_sim_reads_back(sim, row):
    target = _pose(row)
    sim.set_joints(sim.home)  # the solve starts where the arm is
    result = sim.move_camera(target, teleport=True)
    assert result.executed, result.reason
    reached = sim.camera_pose()
    assert np.linalg.norm(reached[:3] - target[:3]) < sim.position_tolerance
    assert _angle(camera_rotation(reached[3:6]), camera_rotation(target[3:6])) < math.degrees(sim.angle_tolerance)
    assert abs(reached[4]) <= math.pi / 2
    # the pose is the tool link's frame, read through PyBullet's own conversion: tool z is the
    # camera's forward axis, tool x its up axis
    quaternion = sim.client.getLinkState(sim.arm, _TOOL_LINK, computeForwardKinematics=True)[5]
    tool = np.array(pybullet.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
    camera = camera_rotation(reached[3:6])
    np.testing.assert_allclose(tool[:, 2], camera[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(tool[:, 0], camera[:, 2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(tool[:, 1], -camera[:, 1], rtol=0, atol=1e-12)
    # the reached pose is itself a target the arm is at
    joints = sim.joints()
    assert sim.check_move(reached) == ""
    assert sim.joints() == pytest.approx(joints)
    assert sim.move_camera(reached, teleport=True).executed
    assert np.linalg.norm(sim.camera_pose()[:3] - reached[:3]) < sim.position_tolerance / 4


@pytest.mark.parametrize("row", POSES)
def test_the_sims_rays_are_the_cameras_rotated_by_its_pose(sim, row):
    sim.set_joints(sim.home)
    assert sim.move_camera(_pose(row), teleport=True).executed
    pose = sim.camera_pose()
    position, rays = sim.camera_rays()
    np.testing.assert_allclose(position, pose[:3], rtol=0, atol=0)
    expected = world_rays(CAMERA, rotation_from_ypr(torch.from_numpy(pose[None, 3:6])))[0]
    np.testing.assert_allclose(rays, expected.reshape(CAMERA.height, CAMERA.width, 3).numpy(), rtol=0, atol=1e-12)


@pytest.mark.parametrize("sensing", ["raycast", "render"])
def test_a_box_on_one_pixels_ray_is_seen_at_that_pixel(sensing):
    """A small box placed along the camera's ray of one off-centre pixel (through vpp's own
    camera model and pose convention) shows at that pixel, rolled or not: alone when the
    rays are cast; TinyRenderer (``"render"``) fills pixels whose corner the box covers, so a
    bigger box there, within one pixel of it (and its depth is only roughly right)."""
    sim = ArmSim(place_plants((2.0, 2.0, 1.4), 0.04, []), CAMERA, base=(1.0, 1.0, 0.4), sensing=sensing)
    half = 0.03 if sensing == "raycast" else 0.06
    try:
        for row in (POSES[1], POSES[2], POSES[4], POSES[5]):
            sim.set_joints(sim.home)
            assert sim.move_camera(_pose(row), teleport=True).executed
            pose = sim.camera_pose()
            rays = world_rays(CAMERA, rotation_from_ypr(torch.from_numpy(pose[None, 3:6])))[0].numpy()
            for v, u in ((1, 6), (4, 2)):
                box = sim.add_box(pose[:3] + 0.6 * rays[v * CAMERA.width + u], (half, half, half))
                distance, _, seg = sim.render()
                sim.client.removeBody(box)
                seen = np.argwhere(seg == box)
                assert [v, u] in seen.tolist(), (row, seen.tolist())
                if sensing == "raycast":
                    assert len(seen) == 1
                    assert 0.6 - half * math.sqrt(3) < distance[v, u] < 0.6 - half
                else:
                    assert np.abs(seen - [v, u]).max() <= 1, (row, seen.tolist())
    finally:
        sim.close()
