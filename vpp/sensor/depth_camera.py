"""The simulated RGB-D camera: pinhole rays cast through the ground truth into a belief.

>>> from vpp.world import BeliefMap, GridGeometry, Label
>>> geo = GridGeometry((0, 0, 0), 0.05, (40, 40, 20))
>>> truth = torch.full((1, 40, 40, 20), int(Label.FREE), dtype=torch.uint8)
>>> truth[0, 30:32, 10:30, 0:20] = Label.OCCUPIED  # a wall at x = 1.5 m
>>> belief = BeliefMap(geo, batch_size=1)
>>> belief.reset(truth)
>>> cam = DepthCamera(PinholeCamera(width=8, height=6))
>>> scan = cam.scan(belief, torch.tensor([[1.0, 1.0, 0.5]]), torch.zeros(1, 3))
>>> round(float(scan.depth[0, 3, 4]), 3)  # the wall is 0.5 m ahead along the optical axis
0.5
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from vpp.sensor.camera import PinholeCamera, rotation_from_ypr, world_rays
from vpp.sensor.kernels import apply_misses, cast_rays, pack_labels
from vpp.sensor.traversal import traverse
from vpp.world.belief import SCAN_FLAG, BeliefMap
from vpp.world.labels import Label

_FACE_NUDGE = 1e-6  # cells


@dataclass
class Scan:
    """One batched camera frame.

    Attributes:
        depth: ``(B, H, W)`` float32 depth along the optical axis in metres (noisy if the
            camera has depth noise); 0 where the ray returned nothing within range.
        label: ``(B, H, W)`` uint8 label of the surface each pixel sees (0: nothing), the
            simulated segmentation (ROI pixels are the fruits).
        new_counts: ``(B, 4)`` int64 cells whose belief label changed, by new label code:
            ``new_counts[:, Label.ROI]`` is the paper's ``N_roi``.
    """

    depth: torch.Tensor
    label: torch.Tensor
    new_counts: torch.Tensor


class DepthCamera:
    """A batched depth camera with pinhole rays and optional Gaussian depth noise.

    Args:
        camera: intrinsics and range.
        depth_noise_std: standard deviation (metres) of zero-mean Gaussian noise added to
            each returned depth. In ``probabilistic`` belief mode the noisy points are what
            the map integrates; in ``ideal`` mode the map takes true labels regardless and
            only the depth image is noisy.
    """

    def __init__(self, camera: PinholeCamera | None = None, depth_noise_std: float = 0.0) -> None:
        if depth_noise_std < 0:
            raise ValueError(f"depth_noise_std must be >= 0 metres, got {depth_noise_std!r}")
        self.camera = camera or PinholeCamera()
        self.depth_noise_std = float(depth_noise_std)
        self._cos_cache: dict[torch.device, torch.Tensor] = {}
        self._range_cache: dict[torch.device, torch.Tensor] = {}

    def _axis_cosines(self, device: torch.device) -> torch.Tensor:
        """``(H * W,)`` cosine between each ray and the optical axis (distance -> depth)."""
        if device not in self._cos_cache:
            self._cos_cache[device] = self.camera.ray_directions(device, torch.float64)[..., 0].reshape(-1)
        return self._cos_cache[device]

    def _max_range(self, device: torch.device) -> float | torch.Tensor:
        """Where the rays end: the camera's one range, or ``(1, H * W)`` per-ray ranges for
        ``range_mode="plane"`` (the kernels take either; a number keeps the default path as it was)."""
        if self.camera.range_mode == "sphere":
            return self.camera.max_range
        if device not in self._range_cache:
            self._range_cache[device] = self.camera.ray_ranges(device).reshape(1, -1)
        return self._range_cache[device]

    def scan(
        self,
        belief: BeliefMap,
        position: torch.Tensor,
        ypr: torch.Tensor,
        ground_truth: torch.Tensor | None = None,
        world_index: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> Scan:
        """Take one frame per environment and update ``belief``.

        Args:
            belief: the map to update (its mode picks the update rule).
            position: ``(B, 3)`` camera positions, metres.
            ypr: ``(B, 3)`` yaw, pitch, roll in radians (see :mod:`vpp.sensor.camera`).
            ground_truth: ``probabilistic`` mode only: true labels ``(G, X, Y, Z)`` or
                already packed ``(G, N)`` (:func:`~vpp.sensor.kernels.pack_labels`); the
                ``ideal`` belief holds its own.
            world_index: ``(B,)`` which ground-truth grid each environment sees (default:
                the only one, or one per environment). Pack the ground truth once per
                scene and pass the packed form: packing copies the whole grid.
            generator: random source for the depth noise.
        """
        device = belief.device
        position = position.to(device)
        dirs = world_rays(self.camera, rotation_from_ypr(ypr.to(device=device, dtype=torch.float64)))
        max_range = self._max_range(device)
        if belief.mode == "ideal":
            if ground_truth is not None:
                raise ValueError("an ideal belief already holds the ground truth; do not pass it to scan()")
            cast = cast_rays(belief.world, belief.geometry, position, dirs, max_range, mark=True)
            distance, new_counts = cast.distance, cast.new_counts
            distance = self._noisy(distance, generator)
        else:
            if ground_truth is None:
                raise ValueError("a probabilistic belief needs the ground truth to cast through")
            world = ground_truth if ground_truth.dim() == 2 else pack_labels(ground_truth.to(device))
            if world_index is None and world.shape[0] == 1:  # one ground truth seen by every environment
                world_index = torch.zeros(position.shape[0], dtype=torch.long, device=device)
            cast = cast_rays(world, belief.geometry, position, dirs, max_range, world_index=world_index)
            distance = self._noisy(cast.distance, generator)
            # A noise-free hit lies exactly on the face of its cell; move the point a hair
            # inside so that it is binned into the cell the ray hit, not its neighbour.
            inside = distance + _FACE_NUDGE * belief.geometry.resolution
            new_counts = integrate_points(belief, position, dirs, inside, cast.label == Label.ROI, max_range)
        B = position.shape[0]
        H, W = self.camera.height, self.camera.width
        depth = torch.where(torch.isfinite(distance), distance * self._axis_cosines(device), 0.0)
        return Scan(
            depth=depth.to(torch.float32).reshape(B, H, W),
            label=cast.label.reshape(B, H, W),
            new_counts=new_counts,
        )

    def _noisy(self, distance: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        if self.depth_noise_std == 0.0:
            return distance
        noise = torch.randn(distance.shape, generator=generator, dtype=distance.dtype, device=distance.device)
        return torch.where(torch.isfinite(distance), (distance + noise * self.depth_noise_std).clamp(min=0.0), distance)


def _endpoints(
    belief: BeliefMap,
    origins: torch.Tensor,
    directions: torch.Tensor,
    distance: torch.Tensor,
    is_roi: torch.Tensor,
    max_range: float | torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Segment lengths ``(B, R)`` and the measured points' cells: env, flat index, is-ROI."""
    hit = torch.isfinite(distance) & (distance <= max_range)
    length = torch.where(hit, distance, torch.as_tensor(max_range, dtype=distance.dtype, device=distance.device))
    geo = belief.geometry
    env, ray = torch.nonzero(hit, as_tuple=True)
    points = origins.to(torch.float64)[env] + distance[env, ray].unsqueeze(-1) * directions.to(torch.float64)[env, ray]
    cells = geo.world_to_cell(points)
    inside = geo.contains_cell(cells)
    return length, env[inside], geo.flat_index(cells[inside]), is_roi[env, ray][inside]


def integrate_points(
    belief: BeliefMap,
    origins: torch.Tensor,
    directions: torch.Tensor,
    distance: torch.Tensor,
    is_roi: torch.Tensor,
    max_range: float | torch.Tensor,
) -> torch.Tensor:
    """Insert measured points into a ``probabilistic`` belief, as OctoMap inserts a cloud.

    Ray ``r`` of environment ``b`` measured a point at ``origins[b] + distance[b, r] *
    directions[b, r]`` (``inf``: no return). The cells between the origin and the point
    are passed (miss); the point's cell is hit, as ROI where ``is_roi``. Rays with no
    return, or beyond ``max_range`` (metres: one number, or per ray, broadcast to
    ``(B, R)``), are passed up to ``max_range`` with no hit. Each
    cell is updated once per scan, a hit winning over a pass.

    The passes run in the traversal kernel (:func:`~vpp.sensor.kernels.apply_misses`),
    the few hit cells in torch; :func:`integrate_points_reference` is the same insertion
    in plain torch, the oracle the tests hold this against.

    Returns ``(B, 4)`` counts of cells whose label changed, by new label.
    """
    length, env, flat, roi = _endpoints(belief, origins, directions, distance, is_roi, max_range)
    occupancy = belief.occupancy.view(-1)
    keys = env * belief.occupancy.shape[1] + flat
    occupancy[keys] = occupancy[keys] | SCAN_FLAG  # hit cells: the pass must leave them alone
    try:
        passed = apply_misses(belief.occupancy, belief.roi, belief.geometry, origins, directions, length)
    finally:
        belief.occupancy.bitwise_and_(0xFF ^ SCAN_FLAG)  # no flag may outlive the scan
    hits = belief.integrate(env, flat, roi, env[:0], flat[:0])
    return passed + hits


def integrate_points_reference(
    belief: BeliefMap,
    origins: torch.Tensor,
    directions: torch.Tensor,
    distance: torch.Tensor,
    is_roi: torch.Tensor,
    max_range: float | torch.Tensor,
) -> torch.Tensor:
    """:func:`integrate_points` in plain torch: the reference traversal, then one update."""
    length, env, flat, roi = _endpoints(belief, origins, directions, distance, is_roi, max_range)
    passed = traverse(belief.geometry, origins.unsqueeze(1), directions, length)
    return belief.integrate(env, flat, roi, passed.env, passed.flat)
