"""The simulated camera: pinhole model, batched exact voxel ray casting, depth frames."""

from vpp.sensor.camera import PinholeCamera, rotation_from_ypr, world_rays
from vpp.sensor.depth_camera import DepthCamera, Scan, integrate_points, integrate_points_reference
from vpp.sensor.kernels import CastResult, apply_misses, cast_rays, pack_labels, segment_histogram
from vpp.sensor.traversal import Traversal, segment_histogram_reference, traverse

__all__ = [
    "CastResult",
    "DepthCamera",
    "PinholeCamera",
    "Scan",
    "Traversal",
    "apply_misses",
    "cast_rays",
    "integrate_points",
    "integrate_points_reference",
    "pack_labels",
    "rotation_from_ypr",
    "segment_histogram",
    "segment_histogram_reference",
    "traverse",
    "world_rays",
]
