"""The paper's egocentric spherical observation map, as a TorchRL transform.

Around the camera, the sphere of directions is cut into ``H`` polar rows and ``W``
azimuth columns, and one ray is cast through the centre of each cell, out to
``max_distance``. Each ray's length is cut into ``D`` equal distance segments; for every
segment the map holds the share of each belief label (unknown, free, occupied, ROI) among
the grid cells the ray passes in it. Rays pass through solid cells: the map describes
what the belief holds around the camera, not what the camera would see.

Layout of ``observation_map``, float32 ``(*batch, 4 * D, H, W)`` (or, with
``dtype="uint8"``, the cell counts the shares are made of; see below):

* channel ``segment * 4 + label`` (label codes of :class:`vpp.world.Label`: 0 unknown,
  1 free, 2 occupied, 3 ROI); segment 0 is nearest the camera. The four labels of one
  segment sum to 1, or are all 0 where the segment lies wholly outside the grid.
* row ``j`` looks at polar angle ``theta_j = (j + 0.5) * pi / H`` from world up (+z): row
  0 looks (almost) straight up, the last row straight down.
* column ``k`` looks at azimuth ``psi_k = k * 2 pi / W`` from the camera's heading,
  counter-clockwise seen from above (towards the camera's left): column 0 is straight
  ahead. Azimuth is the last axis and wraps around, so a conv net over the map should pad
  it circularly (and the polar axis with zeros or replication).

The sphere turns with the camera's yaw only: a ray's world direction is ``Rz(yaw) @
(sin theta cos psi, sin theta sin psi, cos theta)``. It stays gravity-aligned under pitch
and roll, so a row always means the same elevation (row 0 is the ceiling, the last the
floor, whatever the camera's tilt) and the planner sees where the plant is above or
below it; the tilt itself is in the pose history beside the map. Turning the camera by
one azimuth cell (``2 pi / W``) rolls the map by one column: the new column ``k`` is the
old column ``k + 1``.

A grid cell counts in the segment holding the midpoint of the ray's interval inside it,
so a cell straddling a segment boundary counts once. The counts come from the Warp
kernel :func:`vpp.sensor.kernels.segment_histogram` (one thread per ray); the map of
every environment is a single launch.

With ``dtype="uint8"`` the map holds the counts themselves, ``(*batch, 4 * D, H, W)``
uint8: a quarter of the bytes, which is what a replay buffer of 40,000 transitions
stores (2 x 13 KB per transition instead of 2 x 52 KB). The shares are a pure function
of the counts, :func:`shares_from_counts`, which the O-module applies to an integer
input, so a network reads either form and sees the same float32 values, bit for bit.

Usage: the environment puts the pose and, under ``belief``, its
:class:`~vpp.world.BeliefMap` (by reference, as non-tensor data) in its output; the
belief's storage tensors work too (``belief/world``, or ``belief/occupancy`` and
``belief/roi``)::

    transform = ObservationMap(geometry, azimuth_bins=36, polar_bins=18, segments=5)
    td = TensorDict({"pose": pose}, batch_size=[B])
    td.set_non_tensor("belief", belief)  # or td["belief", "world"] = belief.world
    td = transform(td)  # td["observation_map"]: (B, 20, 18, 36)

    env = TransformedEnv(base_env, ObservationMap(geometry))  # inside an env
"""

from __future__ import annotations

import math

import torch
from tensordict import NonTensorData, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Bounded, Composite
from torchrl.envs import Transform

from vpp.sensor.kernels import segment_histogram
from vpp.world.belief import BeliefMap
from vpp.world.grid import GridGeometry
from vpp.world.labels import NUM_LABELS


def sphere_directions(
    azimuth_bins: int,
    polar_bins: int,
    device: torch.device | str = "cpu",
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """Unit directions ``(H * W, 3)`` through the centres of the sphere's cells, body frame.

    Row-major like the map: entry ``j * W + k`` is polar row ``j`` (``theta_j = (j + 0.5)
    * pi / H`` from +z) and azimuth column ``k`` (``psi_k = k * 2 pi / W`` from +x towards
    +y), ``(sin theta cos psi, sin theta sin psi, cos theta)``.
    """
    if azimuth_bins < 1 or polar_bins < 1:
        raise ValueError(f"sphere_directions needs at least one bin per axis, got {azimuth_bins}, {polar_bins}")
    theta = (torch.arange(polar_bins, dtype=torch.float64) + 0.5) * (math.pi / polar_bins)
    psi = torch.arange(azimuth_bins, dtype=torch.float64) * (2 * math.pi / azimuth_bins)
    th, ps = torch.meshgrid(theta, psi, indexing="ij")
    dirs = torch.stack((th.sin() * ps.cos(), th.sin() * ps.sin(), th.cos()), dim=-1)
    return dirs.reshape(-1, 3).to(device=device, dtype=dtype)


#: The map's dtypes: ``"float32"`` shares, or ``"uint8"`` cell counts.
MAP_DTYPES = {"float32": torch.float32, "uint8": torch.uint8}


def shares_from_counts(counts: torch.Tensor, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """The shares map ``(*batch, 4 * D, H, W)`` of a counts map (any integer dtype).

    Each segment's four label counts are divided by their sum (by 1 where the segment
    holds no cell), exactly as :class:`ObservationMap` makes its float32 map, so
    ``shares_from_counts(counts_map)`` equals the float32 map of the same belief and pose.
    With ``dtype=torch.bfloat16`` (what the O-module uses under bf16 autocast) the result
    equals that float32 map cast to bfloat16, at a quarter of the cost (a float32 division
    per cell is the expensive part).

    >>> counts = torch.tensor([3, 1, 0, 0, 0, 0, 0, 0], dtype=torch.uint8).reshape(1, 8, 1, 1)
    >>> shares_from_counts(counts).flatten().tolist()
    [0.75, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    """
    *batch, channels, H, W = counts.shape
    if channels % NUM_LABELS:
        raise ValueError(f"shares_from_counts: {channels} channels is not a multiple of {NUM_LABELS} labels")
    per_label = counts.reshape(-1, NUM_LABELS, H * W).to(dtype)  # (batch x segments, label, cell)
    total = sum(per_label.unbind(1))  # label by label: faster than a strided reduction
    share = per_label / total.clamp_(min=1.0).unsqueeze(1)
    return share.reshape(*batch, channels, H, W)


def _key(*parts: NestedKey) -> tuple[str, ...]:
    """One flat nested key from (possibly nested) parts."""
    out: list[str] = []
    for part in parts:
        out.extend((part,) if isinstance(part, str) else part)
    return tuple(out)


class ObservationMap(Transform):
    """Writes the egocentric spherical observation map of each environment's belief.

    Args:
        geometry: the grid the belief lives on.
        azimuth_bins: columns ``W`` (azimuth cells over the full turn).
        polar_bins: rows ``H`` (polar cells from straight up to straight down).
        segments: distance segments ``D`` per ray.
        max_distance: the rays' length in metres, cut into ``D`` equal segments.
        pose_key: ``(*batch, 6)`` camera pose: x, y, z in metres, yaw, pitch, roll in
            radians (only the position and yaw are used).
        belief_key: the nested entry holding the belief's storage, by reference: ``world``
            (ideal mode, packed ``(*batch, N)`` uint8) or ``occupancy`` and ``roi``
            (probabilistic mode, ``(*batch, N)`` uint8 codes); which is present picks the
            mode.
        out_key: where the map is written, ``(*batch, 4 * D, H, W)`` (see the module
            docstring for the layout).
        dtype: ``"float32"`` (the shares) or ``"uint8"`` (the counts they are made of;
            a quarter of the memory in a replay buffer, the same values for a network).

    The map is computed on the belief's device; the pose is moved there if needed.
    """

    def __init__(
        self,
        geometry: GridGeometry,
        azimuth_bins: int = 36,
        polar_bins: int = 18,
        segments: int = 5,
        max_distance: float = 2.0,
        pose_key: NestedKey = "pose",
        belief_key: NestedKey = "belief",
        out_key: NestedKey = "observation_map",
        dtype: str = "float32",
    ) -> None:
        if azimuth_bins < 1 or polar_bins < 1 or segments < 1:
            raise ValueError(
                f"ObservationMap needs azimuth_bins, polar_bins and segments >= 1, "
                f"got {azimuth_bins}, {polar_bins}, {segments}"
            )
        if not (math.isfinite(max_distance) and max_distance > 0):
            raise ValueError(f"ObservationMap max_distance must be a positive number of metres, got {max_distance!r}")
        if dtype not in MAP_DTYPES:
            raise ValueError(f"ObservationMap dtype must be one of {sorted(MAP_DTYPES)}, got {dtype!r}")
        if dtype == "uint8":
            # A ray crosses at most |dx| + |dy| + |dz| / resolution + 1 cells of one
            # segment: every count must fit in a byte.
            most = math.sqrt(3) * max_distance / segments / geometry.resolution + 1
            if most > 255:
                raise ValueError(
                    f"ObservationMap dtype 'uint8': a segment of {max_distance / segments:.3g} m may hold "
                    f"{most:.0f} cells at resolution {geometry.resolution}, more than a byte counts (255)"
                )
        super().__init__(in_keys=[pose_key, belief_key], out_keys=[out_key])
        self.dtype = dtype
        self.geometry = geometry
        self.azimuth_bins = int(azimuth_bins)
        self.polar_bins = int(polar_bins)
        self.segments = int(segments)
        self.max_distance = float(max_distance)
        self.pose_key = pose_key
        self.belief_key = belief_key
        self.out_key = out_key
        self._directions: dict[torch.device, torch.Tensor] = {}

    @property
    def channels(self) -> int:
        """Channels of the map, ``4 * segments``."""
        return NUM_LABELS * self.segments

    def map_shape(self) -> tuple[int, int, int]:
        """``(4 * D, H, W)``: the map's shape after the batch dimensions."""
        return (self.channels, self.polar_bins, self.azimuth_bins)

    def _body_directions(self, device: torch.device) -> torch.Tensor:
        """The sphere's ``(H * W, 3)`` float64 directions on ``device`` (cached)."""
        if device not in self._directions:
            self._directions[device] = sphere_directions(self.azimuth_bins, self.polar_bins, device, torch.float64)
        return self._directions[device]

    def observation_map(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The map ``(*batch, 4 * D, H, W)`` of the pose and belief in ``tensordict``."""
        held = tensordict.get(self.belief_key, None)
        if isinstance(held, NonTensorData):
            held = held.data
        world = tensordict.get(_key(self.belief_key, "world"), None) if isinstance(held, TensorDictBase) else None
        if isinstance(held, BeliefMap):
            cells, roi = (held.world, None) if held.mode == "ideal" else (held.occupancy, held.roi)
        elif world is not None:
            cells, roi = world, None
        else:
            cells = tensordict.get(_key(self.belief_key, "occupancy"), None)
            roi = tensordict.get(_key(self.belief_key, "roi"), None)
            if cells is None or roi is None:
                raise KeyError(
                    f"ObservationMap: no belief under {self.belief_key!r}: expected 'world' (ideal) "
                    "or 'occupancy' and 'roi' (probabilistic)"
                )
        device = cells.device
        pose = tensordict.get(self.pose_key).to(device)
        batch = pose.shape[:-1]
        pose = pose.reshape(-1, pose.shape[-1])
        B = pose.shape[0]
        H, W = self.polar_bins, self.azimuth_bins
        if B == 0:
            return torch.zeros(*batch, *self.map_shape(), dtype=MAP_DTYPES[self.dtype], device=device)
        cells = cells.reshape(B, -1).contiguous()
        roi = None if roi is None else roi.reshape(B, -1).contiguous()

        body = self._body_directions(device)
        yaw = pose[:, 3].to(torch.float64)
        c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
        bx, by, bz = body[:, 0], body[:, 1], body[:, 2]
        dirs = torch.stack((c * bx - s * by, s * bx + c * by, bz.expand(B, -1)), dim=-1)  # Rz(yaw) @ body

        counts = segment_histogram(
            cells, self.geometry, pose[:, :3], dirs, self.max_distance, self.segments, roi_codes=roi
        )
        # (B, H * W, D, 4) -> (B, D, 4, H, W) -> (B, 4 D, H, W): channel = segment * 4 + label.
        counts = counts.reshape(B, H, W, self.segments, NUM_LABELS).permute(0, 3, 4, 1, 2)
        counts = counts.reshape(B, *self.map_shape())
        out = counts.to(torch.uint8) if self.dtype == "uint8" else shares_from_counts(counts)
        return out.reshape(*batch, *self.map_shape()).contiguous()

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        """Adds the map to a step's (or reset's) output."""
        next_tensordict.set(self.out_key, self.observation_map(next_tensordict))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        """Adds the map to the reset output, so the first observation has one too."""
        return self._call(tensordict_reset)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Adds the map to ``tensordict`` (outside an environment, e.g. in tests)."""
        return self._call(tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        """Adds the map's spec: ``Bounded(0, 1)`` float32 (``Bounded(0, 255)`` uint8 counts)
        of shape ``(*batch, 4 D, H, W)``."""
        observation_spec[self.out_key] = Bounded(
            low=0 if self.dtype == "uint8" else 0.0,
            high=255 if self.dtype == "uint8" else 1.0,
            shape=(*observation_spec.shape, *self.map_shape()),
            dtype=MAP_DTYPES[self.dtype],
            device=observation_spec.device,
        )
        return observation_spec
