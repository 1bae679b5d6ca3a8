"""Pinhole camera model and camera poses.

Frames (one convention everywhere, see ``docs/concepts``): world z up; the camera looks
along its body +x axis, body +y points to the image's left and body +z to its top. A pose
is a position (metres) plus yaw, pitch, roll (radians) applied as in ROS (REP 103):
``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``. With that convention a positive pitch tilts the
view *down* (towards -z) and a positive yaw turns it left (towards +y).

>>> cam = PinholeCamera()
>>> cam.ray_directions().shape
torch.Size([60, 80, 3])
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics of the simulated depth camera (defaults: the paper's sensor).

    Args:
        h_fov_deg: horizontal field of view in degrees (0, 180).
        v_fov_deg: vertical field of view in degrees (0, 180).
        width: rays (pixels) per image row.
        height: image rows.
        max_range: sensor range along each ray, metres.
    """

    h_fov_deg: float = 80.0
    v_fov_deg: float = 60.0
    width: int = 80
    height: int = 60
    max_range: float = 3.0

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
