"""One PyBullet world of the robot-arm experiment: a Franka Panda on a pole among plants.

:class:`ArmSim` owns one headless PyBullet client (``DIRECT``): the arm (from
``pybullet_data``) on a pole, the plants of a :class:`~vpp.scene.Scene` as static meshes
(foliage green, each fruit a separate red body) and an RGB-D camera at the arm's tool.
:class:`~vpp.envs.arm.ArmEnv` holds one per environment.

Camera poses use vpp's convention (``[x, y, z, yaw, pitch, roll]``, body x forward, y
left, z up: :func:`~vpp.sensor.camera.rotation_from_ypr`); the tool frame looks along its
own z axis, so the tool orientation is the camera's times a fixed offset. Orientations are
:class:`scipy.spatial.transform.Rotation` (PyBullet's quaternions are ``[x, y, z, w]``, scipy's
:meth:`~scipy.spatial.transform.Rotation.as_quat` order); the rays are the camera's
(:meth:`~vpp.sensor.camera.PinholeCamera.ray_directions`).

A move (:meth:`ArmSim.move_camera`) solves the inverse kinematics for the target camera
pose, checks the solution reaches it (position and angle tolerances) and that neither it
nor the straight joint-space path to it touches anything (self, pole, plants), and only
then executes it. Execution is joint control (``control="position"``, the default): the
arm's motors track a synchronised joint trajectory, every joint arriving together with the
slowest at its velocity limit, while PyBullet steps the physics; the move costs the
simulated seconds that took. ``control="teleport"`` sets the joints to the solution and
charges the trajectory's duration without stepping (faster, for quick experiments).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet
import pybullet_data
import torch
from pybullet_utils.bullet_client import BulletClient
from scipy.spatial.transform import Rotation

from vpp.scene.layout import Scene
from vpp.scene.meshes import voxel_surface
from vpp.sensor.camera import PinholeCamera, rotation_from_ypr
from vpp.world.labels import Label

__all__ = ["ArmSim", "MoveResult", "camera_rotation"]

#: The tool frame relative to the camera's (``tool = camera * _TOOL_IN_CAMERA``): tool z =
#: camera forward, tool x = camera up.
_TOOL_IN_CAMERA = Rotation.from_matrix([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
#: vpp's yaw, pitch, roll as scipy Euler axes: intrinsic z, y', x'' (``Rz(yaw) Ry(pitch) Rx(roll)``).
_YPR_AXES = "ZYX"
_TOOL_LINK = 11  # panda_grasptarget
_ARM_JOINTS = 7
FOLIAGE_RGBA = (0.15, 0.55, 0.15, 1.0)
FRUIT_RGBA = (0.85, 0.08, 0.05, 1.0)


def camera_rotation(ypr: np.ndarray) -> np.ndarray:
    """The ``(3, 3)`` rotation of yaw, pitch, roll: :func:`vpp.sensor.camera.rotation_from_ypr`, in numpy."""
    return rotation_from_ypr(torch.tensor(ypr, dtype=torch.float64)).numpy()


def _orientation(ypr: np.ndarray) -> Rotation:
    """The camera orientation of yaw, pitch, roll (:func:`camera_rotation`)."""
    return Rotation.from_matrix(camera_rotation(ypr))


def _ypr(orientation: Rotation) -> np.ndarray:
    """Yaw, pitch, roll of a camera orientation: the inverse of :func:`camera_rotation`
    (pitch within +-90 degrees; at exactly +-90, gimbal lock, scipy warns and puts the
    whole turn about the view axis into yaw, roll 0)."""
    return orientation.as_euler(_YPR_AXES)


@dataclass(frozen=True)
class MoveResult:
    """What a move did: ``executed`` (else refused: ``reason``), its simulated ``seconds``."""

    executed: bool
    seconds: float
    reason: str = ""


class ArmSim:
    """The PyBullet side of one arm environment.

    Args:
        scene: the plants (their cells become meshes; fruits separate red bodies).
        camera: the RGB-D camera's intrinsics and range.
        base: the arm's base position on top of the pole (metres).
        position_tolerance: how close (metres) the inverse kinematics must bring the tool
            to a target for the move to count as reachable.
        angle_tolerance_deg: the same for the tool's orientation (degrees).
        near: the renderer's near clipping plane (metres; ``sensing="render"``).
        sensing: ``"raycast"`` or ``"render"`` (see :meth:`render`).
        control: ``"position"`` (motors track the joint trajectory, physics stepped) or
            ``"teleport"`` (joints set to the solution).
        path_step_deg: the largest joint change between two collision checks along a path.
        time_step: the physics step (seconds).
        position_gain: the motors' position gain (joint control).

    Example:
        >>> import math, numpy as np
        >>> from vpp.envs.arm import ArmConfig
        >>> from vpp.scene.layout import place_plants
        >>> sim = ArmSim(place_plants((2.0, 2.0, 1.4), 0.02, []), ArmConfig().camera, base=(1.0, 1.0, 0.4))
        >>> start = np.array([1.5, 1.0, 0.85, 0.0, math.radians(17), 0.0])
        >>> sim.move_camera(start).executed
        True
        >>> result = sim.move_camera(start + [0.1, 0, 0, 0, 0, 0])
        >>> result.executed, round(float(np.linalg.norm(sim.camera_pose()[:3] - start[:3])), 2)
        (True, 0.1)
        >>> sim.close()
    """

    def __init__(
        self,
        scene: Scene,
        camera: PinholeCamera,
        base: tuple[float, float, float],
        position_tolerance: float = 0.01,
        angle_tolerance_deg: float = 3.0,
        near: float = 0.03,
        sensing: str = "raycast",
        control: str = "position",
        path_step_deg: float = 2.0,
        time_step: float = 1 / 240,
        position_gain: float = 0.3,
    ) -> None:
        if sensing not in ("raycast", "render"):
            raise ValueError(f"ArmSim: sensing must be 'raycast' or 'render', got {sensing!r}")
        if control not in ("position", "teleport"):
            raise ValueError(f"ArmSim: control must be 'position' or 'teleport', got {control!r}")
        if path_step_deg <= 0 or time_step <= 0:
            raise ValueError(f"ArmSim: path_step_deg and time_step must be positive, got {path_step_deg}, {time_step}")
        self.sensing = sensing
        self.control = control
        self.path_step = math.radians(path_step_deg)
        self.time_step = float(time_step)
        self.position_gain = float(position_gain)  # PyBullet's default 0.1 lags: slower settling
        self.client = BulletClient(connection_mode=pybullet.DIRECT)
        self.client.setAdditionalSearchPath(pybullet_data.getDataPath())
        self.camera = camera
        self._rays = camera.ray_directions(dtype=torch.float64).numpy()  # (H, W, 3), body frame, once
        self.base = tuple(float(v) for v in base)
        self.position_tolerance = float(position_tolerance)
        self.angle_tolerance = math.radians(angle_tolerance_deg)
        self.near = float(near)
        c = self.client
        c.setTimeStep(self.time_step)  # no gravity (PyBullet's default): a camera arm, no payload
        flags = pybullet.URDF_USE_SELF_COLLISION | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        self.arm = c.loadURDF("franka_panda/panda.urdf", basePosition=self.base, useFixedBase=True, flags=flags)
        self.limits = [c.getJointInfo(self.arm, j)[8:12] for j in range(_ARM_JOINTS)]  # lower, upper, force, velocity
        # Links close in the chain (and the hand with its fingers) overlap in the URDF's
        # collision meshes at any configuration: their contacts are not collisions.
        links = range(-1, c.getNumJoints(self.arm))
        for i in links:
            for j in links:
                if i < j and (j - i <= 2 or i >= _ARM_JOINTS - 1):
                    c.setCollisionFilterPair(self.arm, self.arm, i, j, 0)
        self.pole = self._pole()
        self.fruit_bodies: list[int] = []
        self.plant_bodies: list[int] = []
        self._plants(scene)
        # what a ray that hits a body sees (raycast sensing): the body's colour
        self.colours = {self.arm: (230, 230, 230), self.pole: (128, 128, 128)}
        self.colours |= {b: tuple(round(255 * v) for v in FOLIAGE_RGBA[:3]) for b in self.plant_bodies}
        self.colours |= {b: tuple(round(255 * v) for v in FRUIT_RGBA[:3]) for b in self.fruit_bodies}
        self.home = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]
        self.set_joints(self.home)

    # ------------------------------------------------------------------ building
    def _pole(self) -> int:
        c = self.client
        height = self.base[2]
        shape = c.createCollisionShape(pybullet.GEOM_CYLINDER, radius=0.05, height=height)
        visual = c.createVisualShape(pybullet.GEOM_CYLINDER, radius=0.05, length=height, rgbaColor=(0.5, 0.5, 0.5, 1))
        position = (self.base[0], self.base[1], height / 2 - 0.005)  # just below the arm's base plate
        return c.createMultiBody(0, shape, visual, basePosition=position)

    def _mesh_body(self, mask: np.ndarray, origin, resolution: float, rgba) -> int | None:
        vertices, faces = voxel_surface(mask, origin, resolution)
        if len(faces) == 0:
            return None
        c = self.client
        v, f = vertices.tolist(), faces.reshape(-1).tolist()
        shape = c.createCollisionShape(
            pybullet.GEOM_MESH, vertices=v, indices=f, flags=pybullet.GEOM_FORCE_CONCAVE_TRIMESH
        )
        visual = c.createVisualShape(pybullet.GEOM_MESH, vertices=v, indices=f, rgbaColor=rgba)
        return c.createMultiBody(0, shape, visual)

    def _plants(self, scene: Scene) -> None:
        labels = scene.ground_truth.labels.numpy()
        geo = scene.ground_truth.geometry
        res = geo.resolution
        for plant in scene.plants:
            lo = [round(v / res) for v in plant.box_min]
            hi = [round(v / res) for v in plant.box_max]
            block = labels[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
            origin = tuple(geo.origin[i] + lo[i] * res for i in range(3))
            body = self._mesh_body(block == int(Label.OCCUPIED), origin, res, FOLIAGE_RGBA)
            if body is not None:
                self.plant_bodies.append(body)
            # Each fruit its own red body: its cells within its box.
            index = plant.template.fruit_index.numpy()  # the stamped template: the box's shape
            for k in range(1, int(index.max()) + 1 if index.size else 1):
                fruit = (index == k) & (block == int(Label.ROI))
                body = self._mesh_body(fruit, origin, res, FRUIT_RGBA)
                if body is not None:
                    self.fruit_bodies.append(body)

    def add_box(self, centre, half_extents, rgba=FOLIAGE_RGBA, fruit: bool = False) -> int:
        """A static box body (tests, props); ``fruit`` counts it as a fruit body."""
        c = self.client
        shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=list(half_extents))
        visual = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=list(half_extents), rgbaColor=rgba)
        body = c.createMultiBody(0, shape, visual, basePosition=list(centre))
        self.colours[body] = tuple(round(255 * v) for v in rgba[:3])
        if fruit:
            self.fruit_bodies.append(body)
        return body

    # ------------------------------------------------------------------ state
    def joints(self) -> list[float]:
        return [self.client.getJointState(self.arm, j)[0] for j in range(_ARM_JOINTS)]

    def set_joints(self, q) -> None:
        for j, value in enumerate(q):
            self.client.resetJointState(self.arm, j, float(value))

    def _camera_frame(self) -> tuple[np.ndarray, Rotation]:
        """The camera's position and orientation at the tool."""
        position, quaternion = self.client.getLinkState(self.arm, _TOOL_LINK, computeForwardKinematics=True)[4:6]
        return np.asarray(position), Rotation.from_quat(quaternion) * _TOOL_IN_CAMERA.inv()

    def camera_pose(self) -> np.ndarray:
        """The camera pose ``[x, y, z, yaw, pitch, roll]`` at the tool."""
        position, orientation = self._camera_frame()
        return np.concatenate((position, _ypr(orientation)))

    def camera_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """The camera's position ``(3,)`` and its rays' unit world directions ``(H, W, 3)``:
        :meth:`~vpp.sensor.camera.PinholeCamera.ray_directions` rotated into the world."""
        position, orientation = self._camera_frame()
        return position, self._rays @ orientation.as_matrix().T

    # ------------------------------------------------------------------ moving
    def _touching(self) -> bool:
        c = self.client
        c.performCollisionDetection()
        # penetration deeper than a millimetre, with anything (self-contacts of links that
        # always touch in the URDF are filtered out at construction)
        return any(contact[8] < -1e-3 for contact in c.getContactPoints(bodyA=self.arm))

    def _solve(self, target: np.ndarray, rounds: int = 8) -> tuple[float, float]:
        """Damped least-squares IK, re-linearised from each solution until it converges.

        PyBullet's solver linearises at the current joint state, so each round sets the
        joints to the last solution and solves again. The null-space limits cover every
        movable joint (the fingers too), as PyBullet expects. Returns the position error
        (metres) and angle error (radians) of the last solution.
        """
        c = self.client
        lower = [lim[0] for lim in self.limits] + [0.0, 0.0]
        upper = [lim[1] for lim in self.limits] + [0.04, 0.04]
        ranges = [u - lo for lo, u in zip(lower, upper, strict=True)]
        rest = [*self.joints(), 0.02, 0.02]  # small moves: stay near where the arm is
        goal = _orientation(target[3:6])
        quaternion = (goal * _TOOL_IN_CAMERA).as_quat().tolist()  # the tool's, [x, y, z, w]
        for _ in range(rounds):
            solution = c.calculateInverseKinematics(
                self.arm,
                _TOOL_LINK,
                target[:3].tolist(),
                quaternion,
                lowerLimits=lower,
                upperLimits=upper,
                jointRanges=ranges,
                restPoses=rest,
                maxNumIterations=100,
                residualThreshold=1e-6,
            )[:_ARM_JOINTS]
            self.set_joints([min(max(v, lo), u) for v, lo, u in zip(solution, lower, upper, strict=False)])
            position, orientation = self._camera_frame()
            error = float(np.linalg.norm(position - target[:3]))
            angle = float((orientation.inv() * goal).magnitude())
            if error <= self.position_tolerance / 4 and angle <= self.angle_tolerance / 4:
                break
        return error, angle

    def _path_clear(self, start: np.ndarray, goal: np.ndarray) -> bool:
        """Whether the straight joint-space path from ``start`` to ``goal`` touches nothing.

        Checked at joint steps of at most ``path_step_deg`` (the end pose is checked apart).
        """
        samples = math.ceil(float(np.max(np.abs(goal - start))) / self.path_step)
        for k in range(1, samples):
            self.set_joints(start + (goal - start) * (k / samples))
            if self._touching():
                return False
        return True

    def _drive(self, start: np.ndarray, goal: np.ndarray, duration: float) -> float:
        """Joint control: the motors track the synchronised trajectory ``start -> goal``.

        Every joint moves at a constant speed so that all arrive after ``duration``; then
        the motors hold ``goal`` until the joints settle (within 1 mrad, at most 0.5 s).
        Returns the simulated seconds spent.
        """
        c = self.client
        joints = list(range(_ARM_JOINTS))
        forces = [lim[2] for lim in self.limits]
        gains = [self.position_gain] * _ARM_JOINTS

        def command(positions: list[float], velocities: list[float]) -> None:
            c.setJointMotorControlArray(
                self.arm,
                joints,
                pybullet.POSITION_CONTROL,
                targetPositions=positions,
                targetVelocities=velocities,
                forces=forces,
                positionGains=gains,
            )

        steps = max(1, math.ceil(duration / self.time_step))
        velocity = ((goal - start) / (steps * self.time_step)).tolist()
        self.set_joints(start)  # at rest where the trajectory begins
        for k in range(1, steps + 1):
            command((start + (goal - start) * (k / steps)).tolist(), velocity)
            c.stepSimulation()
        command(goal.tolist(), [0.0] * _ARM_JOINTS)  # hold the goal
        settle = 0
        while np.max(np.abs(np.array(self.joints()) - goal)) > 1e-3 and settle < round(0.5 / self.time_step):
            c.stepSimulation()
            settle += 1
        return (steps + settle) * self.time_step

    def _plan(self, target: np.ndarray, check_path: bool) -> tuple[np.ndarray, np.ndarray, str]:
        """The IK solution for camera pose ``target`` and the checks of a move to it:
        ``(start joints, goal joints, reason)``, ``reason`` empty when the move may run.
        Leaves the joints at the goal (or wherever a failed check left them)."""
        start = np.array(self.joints())
        error, angle = self._solve(target)
        goal = np.array(self.joints())
        reason = ""
        if error > self.position_tolerance or angle > self.angle_tolerance:
            reason = f"unreachable (off by {error * 100:.1f} cm, {math.degrees(angle):.1f} deg)"
        elif self._touching():
            reason = "contact"
        elif check_path and not self._path_clear(start, goal):
            reason = "contact on the way"
        return start, goal, reason

    def check_move(self, target: np.ndarray) -> str:
        """Why a move to camera pose ``target`` would be refused, or ``""`` if it would run.

        The same solve and checks as :meth:`move_camera` (the path check included), from
        the same joints, so the answer is the move's; the arm is left where it was.
        """
        start, _, reason = self._plan(target, check_path=True)
        self.set_joints(start)
        return reason

    def move_camera(self, target: np.ndarray, teleport: bool = False) -> MoveResult:
        """Move the tool to camera pose ``target`` if the arm can reach it without contact.

        ``teleport`` sets the joints whatever :attr:`control` says (placing the arm at an
        episode's start, which costs no episode time).
        """
        start, goal, reason = self._plan(target, check_path=not teleport)
        if reason:
            self.set_joints(start)
            return MoveResult(False, 0.0, reason)
        # the slowest joint at its velocity limit sets the trajectory's duration
        duration = max(abs(a - b) / lim[3] for a, b, lim in zip(goal, start, self.limits, strict=True))
        if teleport or self.control == "teleport":
            self.set_joints(goal)
            return MoveResult(True, float(duration))
        return MoveResult(True, self._drive(start, goal, duration))

    # ------------------------------------------------------------------ sensing
    def render(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(distance, rgb, segmentation)`` of the camera at the tool, ``(H, W)`` each (rgb ``(H, W, 3)``).

        ``distance`` is metres along each pixel's ray (``inf`` where nothing is within
        range), matching :meth:`~vpp.sensor.camera.PinholeCamera.ray_directions`.

        ``sensing="raycast"`` (default) casts those rays against the bodies' collision
        meshes (``rayTestBatch``) and colours each pixel with the colour of the body it
        hit; ``"render"`` takes ``getCameraImage`` (TinyRenderer). The renderer's image is
        off by a few millimetres to centimetres at object edges at some poses (measured:
        median 5 mm, 90th percentile 2.6 cm against the ray cast; half of the fruit pixels'
        points landed outside the fruit's cells, against 4 % cast), so the cast is exact
        and the default.
        """
        if self.sensing == "raycast":
            return self._cast()
        return self._render()

    def _cast(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cam, c = self.camera, self.client
        position, rays = self.camera_rays()
        rays = rays.reshape(-1, 3)
        starts = np.repeat(position[None], len(rays), axis=0)
        ends = starts + cam.max_range * rays
        hits = []
        for i in range(0, len(rays), 8192):  # PyBullet's batch limit
            hits += c.rayTestBatch(starts[i : i + 8192].tolist(), ends[i : i + 8192].tolist())
        body = np.array([h[0] for h in hits], dtype=np.int64)
        fraction = np.array([h[2] for h in hits], dtype=np.float64)
        distance = np.where(body >= 0, fraction * cam.max_range, np.inf)
        palette = np.full((max(max(self.colours), int(body.max())) + 1, 3), 128, dtype=np.uint8)  # unknown: grey
        for b, colour in self.colours.items():
            palette[b] = colour
        rgb = np.where((body >= 0)[:, None], palette[np.maximum(body, 0)], 0).astype(np.uint8)
        shape = (cam.height, cam.width)
        return distance.reshape(shape), rgb.reshape(*shape, 3), body.reshape(shape)

    def _render(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cam, c = self.camera, self.client
        eye, orientation = self._camera_frame()
        rotation = orientation.as_matrix()
        view = c.computeViewMatrix(eye.tolist(), (eye + rotation[:, 0]).tolist(), rotation[:, 2].tolist())
        far = cam.max_range
        projection = c.computeProjectionMatrixFOV(cam.v_fov_deg, cam.width / cam.height, self.near, far)
        _, _, rgba, depth, seg = c.getCameraImage(
            cam.width, cam.height, view, projection, renderer=pybullet.ER_TINY_RENDERER
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)
        depth = np.asarray(depth, dtype=np.float64).reshape(cam.height, cam.width)
        z = far * self.near / (far - (far - self.near) * depth)  # metric depth along the optical axis
        forward = self._rays[..., 0]
        distance = np.where(depth < 1.0 - 1e-6, z / forward, np.inf)
        distance = np.where(distance <= far, distance, np.inf)
        return distance, rgba[..., :3], np.asarray(seg).reshape(cam.height, cam.width)

    def close(self) -> None:
        self.client.disconnect()
