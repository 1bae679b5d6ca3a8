"""Pinhole camera model and camera poses.

Frames (one convention everywhere, see ``docs/concepts``): world z up; the camera looks
along its body +x axis, body +y points to the image's left and body +z to its top. A pose
is a position (metres) plus yaw, pitch, roll (radians) applied as in ROS (REP 103):
``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``. With that convention a positive pitch tilts the
view *down* (towards -z) and a positive yaw turns it left (towards +y).

Each ray ends at the camera's range: on a sphere of radius ``max_range`` (the default), or,
with ``range_mode="plane"``, on the plane through the endpoints of the four corner rays
at ``max_range``, as the reference implementation ends its rays (see :class:`PinholeCamera`).

>>> cam = PinholeCamera()
>>> cam.ray_directions().shape
torch.Size([60, 80, 3])
>>> round(PinholeCamera(v_fov_deg=74.0, range_mode="plane").plane_distance, 2)  # the reference's reach ahead
1.99
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch

#: How far each ray reaches: ``max_range`` along every ray, or as far as the corner rays' plane.
RangeMode = Literal["sphere", "plane"]
RANGE_MODES: tuple[str, ...] = ("sphere", "plane")


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics of the simulated depth camera (defaults: the paper's sensor).

    Args:
        h_fov_deg: horizontal field of view in degrees (0, 180).
        v_fov_deg: vertical field of view in degrees (0, 180).
        width: rays (pixels) per image row.
        height: image rows.
        max_range: sensor range, metres: along each ray (``"sphere"``) or along the four
            corner rays (``"plane"``).
        range_mode: where rays end. ``"sphere"``: every ray reaches ``max_range``.
            ``"plane"``: every ray ends on the plane through the endpoints of the four
            corner rays (the field of view's corners) at ``max_range``, a plane
            :attr:`plane_distance` ahead of the camera, so the reach falls from
            ``max_range`` at the corners to ``plane_distance`` straight ahead. The
            reference implementation ends its rays so (``pybind11_modules/
            field_env_3d_helper.cpp``, ``update_grid_inds_in_view`` and
            ``update_until_obstacle``: rays from the camera to the points of the
            rectangle whose corners ``FieldP3D.compute_fov`` in
            ``environment/field_p3d.py`` puts at ``max_sensor_range``).

    The reference's corner rays turn the optical axis 40 deg about the camera's up axis
    and 30 deg about its side axis, so they span 80 x 74.0 deg of the image plane
    (``2 atan(tan 30 / cos 40)``); with that field of view the pinhole's corner rays are
    the reference's, and ``"plane"`` reaches exactly as far as the reference along every
    ray: 3.0 m at the corners, 1.99 m ahead (``conf/sensor/paper_task.yaml``).

    >>> cam = PinholeCamera(v_fov_deg=74.0, range_mode="plane")
    >>> ahead = torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64)
    >>> round(float(cam.reach(ahead)[0]), 3), round(float(cam.reach(cam.corner_directions())[0]), 3)
    (1.99, 3.0)
    """

    h_fov_deg: float = 80.0
    v_fov_deg: float = 60.0
    width: int = 80
    height: int = 60
    max_range: float = 3.0
    range_mode: RangeMode = "sphere"

    def __post_init__(self) -> None:
        for name in ("h_fov_deg", "v_fov_deg"):
            value = getattr(self, name)
            if not 0.0 < value < 180.0:
                raise ValueError(f"camera {name} must be in (0, 180) degrees, got {value!r}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"camera {name} must be a positive integer, got {value!r}")
        if not (math.isfinite(self.max_range) and self.max_range > 0):
            raise ValueError(f"camera max_range must be a positive number of metres, got {self.max_range!r}")
        if self.range_mode not in RANGE_MODES:
            raise ValueError(f"camera range_mode must be one of {', '.join(RANGE_MODES)}; got {self.range_mode!r}")

    @property
    def num_rays(self) -> int:
        """Rays per image (``width * height``)."""
        return self.width * self.height

    @property
    def focal_lengths(self) -> tuple[float, float]:
        """``(fx, fy)`` in pixels: half the image over the tangent of half the field of view."""
        fx = (self.width / 2) / math.tan(math.radians(self.h_fov_deg) / 2)
        fy = (self.height / 2) / math.tan(math.radians(self.v_fov_deg) / 2)
        return fx, fy

    def ray_directions(self, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """Unit ray directions in the camera body frame, ``(height, width, 3)``.

        Exactly the pinhole model: the ray through pixel centre ``(u + 0.5, v + 0.5)`` points
        at ``(1, -(u + 0.5 - W/2) / fx, -(v + 0.5 - H/2) / fy)``, normalised. Row 0 is the top
        of the image, column 0 its left, so the outermost rays lie half a pixel inside the
        field of view (the reference spread rays on a flat rectangle; this does not).
        """
        fx, fy = self.focal_lengths
        u = torch.arange(self.width, dtype=torch.float64) + 0.5
        v = torch.arange(self.height, dtype=torch.float64) + 0.5
        vv, uu = torch.meshgrid(v, u, indexing="ij")
        dirs = torch.stack(
            (torch.ones_like(uu), -(uu - self.width / 2) / fx, -(vv - self.height / 2) / fy),
            dim=-1,
        )
        dirs = dirs / dirs.norm(dim=-1, keepdim=True)
        return dirs.to(device=device, dtype=dtype)

    def corner_directions(self, dtype: torch.dtype = torch.float64) -> torch.Tensor:
        """Unit directions ``(4, 3)`` of the field of view's corners (the image plane's, not
        the corner pixels' centres), body frame: top left, top right, bottom left, bottom right.
        """
        ty = math.tan(math.radians(self.h_fov_deg) / 2)
        tz = math.tan(math.radians(self.v_fov_deg) / 2)
        corners = torch.tensor([[1.0, sy * ty, sz * tz] for sz in (1, -1) for sy in (1, -1)], dtype=torch.float64)
        return (corners / corners.norm(dim=-1, keepdim=True)).to(dtype)

    @property
    def plane_distance(self) -> float:
        """How far ahead the plane through the corner rays' endpoints at ``max_range`` lies, metres.

        ``max_range`` times the cosine between a corner ray and the optical axis; where
        ``range_mode="plane"`` rays end on this plane.

        >>> round(PinholeCamera().plane_distance, 3)  # 80 x 60 deg: corners 45.5 deg off the axis
        2.102
        """
        return self.max_range * float(self.corner_directions()[0, 0])

    def reach(self, directions: torch.Tensor) -> torch.Tensor:
        """How far rays along body-frame unit ``directions`` ``(..., 3)`` reach, metres ``(...)``.

        ``max_range`` for ``"sphere"``; for ``"plane"`` the distance to the corner rays'
        plane, ``plane_distance / d_x`` (only meant for directions inside the field of view).
        """
        if self.range_mode == "sphere":
            return torch.full(directions.shape[:-1], self.max_range, dtype=directions.dtype, device=directions.device)
        return self.plane_distance / directions[..., 0]

    def ray_ranges(self, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float64) -> torch.Tensor:
        """Where each ray of :meth:`ray_directions` ends, metres from the camera, ``(height, width)``.

        >>> ranges = PinholeCamera(range_mode="plane").ray_ranges()
        >>> 2.10 < float(ranges.min()) < float(ranges.max()) < 3.0
        True
        """
        return self.reach(self.ray_directions(device, torch.float64)).to(dtype)


def rotation_from_ypr(ypr: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` from yaw, pitch, roll ``(..., 3)`` (radians).

    ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``; the columns of ``R`` are the camera's body
    axes in world coordinates, so ``R[..., :, 0]`` is the viewing direction.

    >>> R = rotation_from_ypr(torch.tensor([math.pi / 2, 0.0, 0.0]))
    >>> [round(v, 6) + 0.0 for v in R[:, 0].tolist()]  # looking along +y
    [0.0, 1.0, 0.0]
    """
    yaw, pitch, roll = ypr.unbind(-1)
    cy, sy = torch.cos(yaw), torch.sin(yaw)
    cp, sp = torch.cos(pitch), torch.sin(pitch)
    cr, sr = torch.cos(roll), torch.sin(roll)
    row0 = torch.stack((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr), dim=-1)
    row1 = torch.stack((sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr), dim=-1)
    row2 = torch.stack((-sp, cp * sr, cp * cr), dim=-1)
    return torch.stack((row0, row1, row2), dim=-2)


def world_rays(camera: PinholeCamera, rotation: torch.Tensor) -> torch.Tensor:
    """World-frame unit ray directions ``(B, H * W, 3)`` for camera rotations ``(B, 3, 3)``."""
    body = camera.ray_directions(device=rotation.device, dtype=rotation.dtype).reshape(-1, 3)
    return torch.einsum("bij,rj->bri", rotation, body)
