"""Procedural pepper-like plants, built as meshes with trimesh and voxelized to templates.

A plant is a slightly leaning stem, branches that leave it upward and outward and bend
toward the horizontal, thin leaves along the branches and a crown at the top, and fruits
(pepper-like superellipsoids, solid, ``ROI``) hanging from the branches on short stalks
below the leaves, so that many are hidden from some sides. Leaves are single-sided
surfaces, voxelized as surfaces: a one-cell-thick sheet that a camera ray cannot pass.

:class:`PlantParams` holds ranges; a seed draws one plant from them, reproducibly (numpy
``Generator``): the same parameters and seed give the same template, cell for cell.
Presets mirror the reference plant's variants: ``default``, ``more_leaves``,
``one_fruit``, ``no_fruit``.

>>> t = generate_plant(PlantParams.preset("one_fruit"), resolution=0.02, seed=3)
>>> t.num_fruits, 0.5 <= t.height <= 0.9 + 0.02
(1, True)
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
import torch
import trimesh

from vpp.scene.templates import PlantTemplate
from vpp.world.io import voxelize
from vpp.world.labels import Label

__all__ = ["PRESETS", "PlantParams", "cached_plant", "generate_plant"]

_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))
# Polygon sides of stem/branch cylinders: a few mm across, 8 sides is round enough at 5 mm+.
_SECTIONS = 8
# Vertices of a leaf sheet along its length and across it.
_LEAF_NU, _LEAF_NV = 8, 5


def _range(value: float | tuple[float, float], name: str) -> tuple[float, float]:
    lo, hi = (value, value) if isinstance(value, int | float) else tuple(value)
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi or lo < 0:
        raise ValueError(f"PlantParams.{name} must be a number or a (low, high) range, 0 <= low <= high; got {value!r}")
    return (lo, hi)


@dataclass(frozen=True)
class PlantParams:
    """Ranges a procedural plant is drawn from (each a ``(low, high)`` pair or one number).

    Attributes:
        height: plant height in metres (top of the crown).
        num_branches: branches leaving the stem.
        leaves_per_branch: leaves along each branch (plus one at its tip).
        crown_leaves: leaves at the top of the stem.
        leaf_length: leaf blade length in metres; width is ``leaf_aspect`` times that.
        leaf_aspect: leaf width / length.
        num_fruits: fruits on the plant.
        fruit_size: fruit length (largest extent) in metres, within 0.04-0.10 for peppers.
        branch_reach: branch length as a fraction of the plant height.
        stem_radius, branch_radius: in metres.
        seed: the default seed of :func:`generate_plant`.
        name: the preset this came from (names the templates).

    >>> PlantParams.preset("no_fruit").num_fruits
    (0, 0)
    >>> PlantParams(height=0.8).height
    (0.8, 0.8)
    """

    height: tuple[float, float] = (0.5, 0.9)
    num_branches: tuple[float, float] = (6, 8)
    leaves_per_branch: tuple[float, float] = (5, 7)
    crown_leaves: tuple[float, float] = (4, 6)
    leaf_length: tuple[float, float] = (0.08, 0.13)
    leaf_aspect: tuple[float, float] = (0.4, 0.55)
    num_fruits: tuple[float, float] = (4, 7)
    fruit_size: tuple[float, float] = (0.05, 0.09)
    branch_reach: tuple[float, float] = (0.2, 0.28)
    stem_radius: float = 0.007
    branch_radius: float = 0.004
    seed: int = 0
    name: str = "default"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name in ("stem_radius", "branch_radius", "seed", "name"):
                continue
            object.__setattr__(self, f.name, _range(getattr(self, f.name), f.name))
        if self.height[0] <= 0.1:
            raise ValueError(f"PlantParams.height must be above 0.1 m, got {self.height!r}")
        if self.fruit_size[0] <= 0 and self.num_fruits[1] > 0:
            raise ValueError(f"PlantParams.fruit_size must be positive, got {self.fruit_size!r}")
        if self.num_fruits[1] > 0 and self.num_branches[0] < 1:
            raise ValueError("PlantParams: fruits hang from branches, so num_branches must be >= 1 when num_fruits > 0")
        if not (self.stem_radius > 0 and self.branch_radius > 0):
            raise ValueError(
                f"PlantParams radii must be positive, got stem {self.stem_radius!r}, branch {self.branch_radius!r}"
            )

    @classmethod
    def preset(cls, name: str, **overrides: object) -> PlantParams:
        """The named preset (``default``, ``more_leaves``, ``one_fruit``, ``no_fruit``), with overrides.

        >>> PlantParams.preset("more_leaves", seed=4).seed
        4
        """
        if name not in PRESETS:
            raise ValueError(f"unknown plant preset {name!r}; valid presets: {', '.join(PRESETS)}")
        return dataclasses.replace(PRESETS[name], **overrides)  # type: ignore[arg-type]


#: The reference plant's variants: the plant, denser foliage, a single fruit, no fruit.
PRESETS: dict[str, PlantParams] = {
    "default": PlantParams(name="default"),
    "more_leaves": PlantParams(
        name="more_leaves", leaves_per_branch=(8, 11), crown_leaves=(6, 8), leaf_length=(0.1, 0.15)
    ),
    "one_fruit": PlantParams(name="one_fruit", num_fruits=1),
    "no_fruit": PlantParams(name="no_fruit", num_fruits=0),
}


def generate_plant(params: PlantParams, resolution: float = 0.01, seed: int | None = None) -> PlantTemplate:
    """Draw one plant from ``params`` with ``seed`` (default ``params.seed``) and voxelize it.

    Args:
        params: the ranges to draw from.
        resolution: cell edge in metres.
        seed: the plant's seed; the same params, resolution and seed give the same template.

    Returns:
        A template named ``"<preset>#<seed>"`` with one fruit record per fruit mesh.

    >>> a = generate_plant(PlantParams(), 0.02, seed=1)
    >>> b = generate_plant(PlantParams(), 0.02, seed=1)
    >>> bool((a.grid.labels == b.grid.labels).all())
    True
    """
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"generate_plant: resolution must be a positive number of metres, got {resolution!r}")
    seed = params.seed if seed is None else int(seed)
    rng = np.random.default_rng(seed)
    shoots, leaves, branches = _skeleton(params, rng)
    fruits, stalks = _fruits(params, rng, branches, leaves)

    # Stem, branches and stalks are closed tubes (filled); leaves are open sheets (surfaces).
    woody = trimesh.util.concatenate(shoots + stalks)
    parts: list[tuple[np.ndarray, int]] = [(_cells(woody, resolution, fill=True), int(Label.OCCUPIED))]
    if leaves:
        parts.append((_cells(trimesh.util.concatenate(leaves), resolution, fill=False), int(Label.OCCUPIED)))
    # One voxelization per fruit: each fruit's own cells give its record.
    fruit_cells = [_cells(f, resolution, fill=True) for f in fruits]

    every = np.concatenate([c for c, _ in parts] + fruit_cells)
    every = every[every[:, 2] >= 0]  # nothing grows below the ground
    lower = every.min(axis=0)
    lower[2] = 0
    shape = tuple(int(v) for v in every.max(axis=0) - lower + 1)
    labels = np.full(shape, int(Label.FREE), dtype=np.uint8)
    index = np.zeros(shape, dtype=np.int16)
    for cells, code in parts:
        local = cells[cells[:, 2] >= 0] - lower
        labels[local[:, 0], local[:, 1], local[:, 2]] = code
    for k, cells in enumerate(fruit_cells, start=1):
        local = cells[cells[:, 2] >= 0] - lower
        labels[local[:, 0], local[:, 1], local[:, 2]] = int(Label.ROI)  # fruit wins over leaf
        index[local[:, 0], local[:, 1], local[:, 2]] = k

    # The stem stands on the cell corner (0, 0): the grid keeps the meshes' frame.
    origin = (float(lower[0]) * resolution, float(lower[1]) * resolution, 0.0)
    return PlantTemplate.from_labels(
        f"{params.name}#{seed}",
        torch.from_numpy(labels),
        resolution,
        fruit_index=torch.from_numpy(index),
        origin=origin,
        centre=False,
    )


@functools.lru_cache(maxsize=128)
def cached_plant(params: PlantParams, seed: int, resolution: float) -> PlantTemplate:
    """:func:`generate_plant`, generated once per ``(params, seed, resolution)`` and then shared.

    Scenes draw their plants from here, so a scene reset costs only the stamping.
    """
    return generate_plant(params, resolution, seed)


def _cells(mesh: trimesh.Trimesh, resolution: float, fill: bool) -> np.ndarray:
    """Integer lattice cells ``(N, 3)`` (cell ``c`` spans ``c * resolution`` to ``(c + 1) * resolution``)."""
    grid = voxelize([(mesh, Label.OCCUPIED)], resolution, fill=fill)
    lower = np.rint(np.asarray(grid.geometry.origin) / resolution).astype(np.int64)
    return np.argwhere((grid.labels != int(Label.FREE)).numpy()) + lower


# -- geometry ---------------------------------------------------------------------------


@dataclass
class _Branch:
    points: np.ndarray  # (k, 3) polyline from the stem outward
    azimuth: float


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1])) if bounds[1] > bounds[0] else float(bounds[0])


def _integer(rng: np.random.Generator, bounds: tuple[float, float]) -> int:
    return int(rng.integers(round(bounds[0]), round(bounds[1]) + 1))


def _skeleton(
    params: PlantParams, rng: np.random.Generator
) -> tuple[list[trimesh.Trimesh], list[trimesh.Trimesh], list[_Branch]]:
    """Stem, branches (cylinders) and leaves (sheets), scaled so the top is at the drawn height."""
    height = _uniform(rng, params.height)
    lean = rng.normal(0.0, 0.025, size=2) * height
    # The stem is a gentle curve; its top leaves the room for the crown's leaf rise.
    stem_top = 0.9 * height
    t = np.linspace(0.0, 1.0, 5)
    stem = np.stack([lean[0] * t**2, lean[1] * t**2, stem_top * t], axis=1)
    shoots = _tube(stem, params.stem_radius, params.stem_radius * 0.6)
    leaves: list[trimesh.Trimesh] = []
    branches: list[_Branch] = []

    n_branches = _integer(rng, params.num_branches)
    phase = rng.uniform(0, 2 * math.pi)
    for i in range(n_branches):
        frac = 0.25 + 0.55 * (i + rng.uniform(0.2, 0.8)) / max(n_branches, 1)
        start = _along(stem, frac)
        azimuth = phase + i * _GOLDEN_ANGLE + rng.normal(0, 0.25)
        reach = _uniform(rng, params.branch_reach) * height * (1.15 - 0.3 * frac)
        elevation = math.radians(rng.uniform(35, 60))
        points = [start]
        direction = _direction(azimuth, elevation)
        for _ in range(4):
            points.append(points[-1] + direction * reach / 4)
            # Gravity bends the branch toward the horizontal as it goes.
            elevation *= 0.7
            direction = _direction(azimuth + rng.normal(0, 0.1), elevation)
        polyline = np.array(points)
        branches.append(_Branch(polyline, azimuth))
        shoots += _tube(polyline, params.branch_radius, params.branch_radius * 0.6)
        n_leaves = _integer(rng, params.leaves_per_branch)
        for j in range(n_leaves + 1):
            tip = j == n_leaves
            base = _along(polyline, 1.0 if tip else 0.35 + 0.6 * j / max(n_leaves, 1))
            side = 0.0 if tip else (1 if j % 2 else -1) * rng.uniform(0.4, 1.1)
            leaves.append(_leaf(params, rng, base, azimuth + side, pitch=rng.uniform(-0.45, 0.05)))

    top = stem[-1]
    n_crown = _integer(rng, params.crown_leaves)
    for j in range(n_crown):
        azimuth = phase + 2 * math.pi * (j + rng.uniform(-0.2, 0.2)) / max(n_crown, 1)
        leaves.append(_leaf(params, rng, top, azimuth, pitch=rng.uniform(0.1, 0.5)))

    # Scale everything about the base so that the highest point is exactly the drawn height.
    tallest = max(float(m.vertices[:, 2].max()) for m in shoots + leaves)
    scale = height / tallest
    for m in shoots + leaves:
        m.apply_scale(scale)
    for b in branches:
        b.points = b.points * scale
    return shoots, leaves, branches


def _fruits(
    params: PlantParams, rng: np.random.Generator, branches: list[_Branch], leaves: list[trimesh.Trimesh]
) -> tuple[list[trimesh.Trimesh], list[trimesh.Trimesh]]:
    """Fruits hanging from branches on short stalks, apart, each under a leaf (added to ``leaves``)."""
    n_fruits = _integer(rng, params.num_fruits)
    fruits: list[trimesh.Trimesh] = []
    stalks: list[trimesh.Trimesh] = []
    boxes: list[np.ndarray] = []
    gap = 0.02  # metres between fruit boxes, so each fruit stays its own ROI component
    tries = 400
    for _ in range(n_fruits):
        for attempt in range(tries):
            branch = branches[int(rng.integers(len(branches)))]
            attach = _along(branch.points, rng.uniform(0.1, 0.9))
            # A crowded plant gets smaller fruits rather than none: the size range shrinks
            # toward its low end as the tries run out.
            lo_size, hi_size = params.fruit_size
            length = lo_size + (hi_size - lo_size) * rng.uniform() * (1 - attempt / tries)
            mesh = _pepper(rng, length)
            # Stalks hang down and a little sideways, so fruits of one branch need not stack.
            sideways = _direction(rng.uniform(0, 2 * math.pi), 0.0) * rng.uniform(0.0, 0.03)
            centre = attach + sideways - np.array([0.0, 0.0, rng.uniform(0.01, 0.025) + length / 2])
            lo, hi = centre + mesh.bounds[0], centre + mesh.bounds[1]
            if lo[2] < 0.03 or math.hypot(*centre[:2]) < 0.5 * (hi[0] - lo[0]) + params.stem_radius + 0.005:
                continue
            if any(((lo < b[1] + gap) & (hi > b[0] - gap)).all() for b in boxes):
                continue
            boxes.append(np.stack([lo, hi]))
            fruits.append(mesh.apply_translation(centre))
            stalks += _tube(np.stack([attach, centre + np.array([0.0, 0.0, length * 0.4])]), 0.003, 0.003)
            # A leaf over each fruit, from its stalk outward: fruits sit in the leaves' shade.
            leaves.append(_leaf(params, rng, attach, branch.azimuth + rng.normal(0, 0.5), pitch=rng.uniform(-0.2, 0.1)))
            break
        else:
            raise ValueError(
                f"PlantParams: could not hang {n_fruits} fruits of size {params.fruit_size} m "
                f"apart on {len(branches)} branches; ask for fewer or smaller fruits"
            )
    return fruits, stalks


def _pepper(rng: np.random.Generator, length: float) -> trimesh.Trimesh:
    """A closed pepper-like superellipsoid of ``length`` metres along z, centred at 0, tapering down."""
    sphere = trimesh.creation.icosphere(subdivisions=2)
    n = sphere.vertices
    a = 0.5 * length * rng.uniform(0.65, 0.95)  # half width
    c = 0.5 * length  # half length
    e1, e2 = rng.uniform(0.5, 0.9), rng.uniform(0.6, 1.0)  # squareness along z, around z
    # Radial superellipsoid: scale each unit direction so it lands on the surface.
    xy = (np.abs(n[:, 0] / a) ** (2 / e2) + np.abs(n[:, 1] / a) ** (2 / e2)) ** (e2 / e1)
    f = (xy + np.abs(n[:, 2] / c) ** (2 / e1)) ** (-e1 / 2)
    v = n * f[:, None]
    taper = rng.uniform(0.1, 0.35)  # the lower end is narrower
    v[:, :2] *= (1 + taper * v[:, 2:3] / c) / (1 + taper)
    mesh = trimesh.Trimesh(v, sphere.faces, process=False)
    tilt = trimesh.transformations.rotation_matrix(rng.uniform(0, 0.35), [*_direction(rng.uniform(0, 6.3), 0)[:2], 0])
    return mesh.apply_transform(tilt)


def _leaf(
    params: PlantParams, rng: np.random.Generator, base: np.ndarray, azimuth: float, pitch: float
) -> trimesh.Trimesh:
    """An elliptic, slightly cupped, drooping leaf sheet from ``base`` toward ``azimuth``."""
    length = _uniform(rng, params.leaf_length)
    width = length * _uniform(rng, params.leaf_aspect)
    u = np.linspace(0.0, 1.0, _LEAF_NU)
    v = np.linspace(-1.0, 1.0, _LEAF_NV)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    half = 0.5 * width * np.sqrt(np.clip(1 - (2 * uu - 1) ** 2, 0, 1))  # elliptic outline
    droop = rng.uniform(0.15, 0.35) * length
    cup = rng.uniform(0.05, 0.15) * width
    local = np.stack([uu * length, vv * half, -droop * uu**2 + cup * vv**2], axis=-1).reshape(-1, 3)
    # Petiole gap: the blade starts a little way from the branch.
    local[:, 0] += 0.01
    i, j = np.meshgrid(np.arange(_LEAF_NU - 1), np.arange(_LEAF_NV - 1), indexing="ij")
    a = (i * _LEAF_NV + j).ravel()
    b = a + _LEAF_NV  # the vertex one step along the leaf
    faces = np.concatenate([np.stack([a, b, a + 1], 1), np.stack([a + 1, b, b + 1], 1)])
    roll = rng.normal(0, 0.3)
    rotation = _rotation_z(azimuth) @ _rotation_y(-pitch) @ _rotation_x(roll)
    return trimesh.Trimesh(local @ rotation.T + base, faces, process=False)


def _tube(points: np.ndarray, r0: float, r1: float) -> list[trimesh.Trimesh]:
    """A closed tube along a polyline, radius tapering from ``r0`` to ``r1`` (one mesh, capped).

    Built directly rather than as trimesh cylinders per segment: one ring per point, so the
    joints are seamless and a plant's hundreds of segments cost microseconds each.
    """
    n = len(points)
    tangents = np.gradient(points, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    # One reference direction per tube, far from its mean direction, keeps the rings untwisted.
    mean = tangents.mean(axis=0)
    ref = np.eye(3)[int(np.argmin(np.abs(mean)))]
    u = np.cross(tangents, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(tangents, u)
    theta = 2 * np.pi * np.arange(_SECTIONS) / _SECTIONS
    radii = np.linspace(r0, r1, n)[:, None, None]
    rings = points[:, None, :] + radii * (
        np.cos(theta)[None, :, None] * u[:, None] + np.sin(theta)[None, :, None] * v[:, None]
    )
    vertices = np.concatenate([rings.reshape(-1, 3), points[[0, -1]]])
    j = np.arange(_SECTIONS)
    jn = (j + 1) % _SECTIONS
    faces = []
    for i in range(n - 1):
        a, b = i * _SECTIONS + j, (i + 1) * _SECTIONS + j
        an, bn = i * _SECTIONS + jn, (i + 1) * _SECTIONS + jn
        faces += [np.stack([a, b, an], 1), np.stack([an, b, bn], 1)]
    first, last = n * _SECTIONS, n * _SECTIONS + 1
    faces += [np.stack([np.full(_SECTIONS, first), jn, j], 1)]
    faces += [np.stack([np.full(_SECTIONS, last), (n - 1) * _SECTIONS + j, (n - 1) * _SECTIONS + jn], 1)]
    return [trimesh.Trimesh(vertices, np.concatenate(faces), process=False)]


def _along(points: np.ndarray, frac: float) -> np.ndarray:
    """The point at fraction ``frac`` of a polyline's length."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    target = np.clip(frac, 0.0, 1.0) * cum[-1]
    i = min(int(np.searchsorted(cum, target, side="right")) - 1, len(seg) - 1)
    w = (target - cum[i]) / seg[i] if seg[i] > 0 else 0.0
    return points[i] + w * (points[i + 1] - points[i])


def _direction(azimuth: float, elevation: float) -> np.ndarray:
    horizontal = math.cos(elevation)
    return np.array([math.cos(azimuth) * horizontal, math.sin(azimuth) * horizontal, math.sin(elevation)])


def _rotation_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rotation_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rotation_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
