"""Figures of one episode, after the paper's: the observation map (Fig. 4) and the camera path (Fig. 7a).

:func:`plot_observation_map` draws one environment's egocentric map
(:mod:`vpp.transforms.observation_map`) as one panel per distance segment: each pixel mixes
the class colours by their shares, so a pure-ROI cell is pure red and a cell outside the
world, with no share at all, is light grey. :func:`plot_trajectory` draws a scene's plants
and the camera's path through it in 3D. Both return a :class:`matplotlib.figure.Figure`
made without pyplot (no display needed) and write a PNG when given a path;
:func:`episode_figures` plays a random episode and writes both.

>>> import torch
>>> m = torch.zeros(8, 2, 4)  # two segments, 2 polar rows, 4 azimuth columns
>>> m[3] = 1.0  # segment 0 is all ROI; segment 1 lies outside the world
>>> rgb = observation_map_rgb(m)
>>> rgb.shape, rgb[0, 0, 0].tolist() == list(MAP_COLOURS[3]), rgb[1, 0, 0].tolist() == list(OUTSIDE_COLOUR)
((2, 2, 4, 3), True, True)
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure  # the object API: no pyplot state, no display needed
from matplotlib.patches import Patch
from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)
from tensordict import TensorDictBase

from vpp.envs.keys import KEYS
from vpp.scene.layout import Scene
from vpp.world.grid import LabelGrid
from vpp.world.labels import NUM_LABELS, Label

__all__ = [
    "MAP_COLOURS",
    "OUTSIDE_COLOUR",
    "episode_figures",
    "observation_map_rgb",
    "panorama_columns",
    "plot_observation_map",
    "plot_trajectory",
]

#: Observation-map colours by label code, as in the paper: unknown yellow, free green, occupied blue, ROI red.
MAP_COLOURS: tuple[tuple[float, float, float], ...] = (
    (0.98, 0.80, 0.08),
    (0.18, 0.66, 0.24),
    (0.13, 0.33, 0.85),
    (0.86, 0.08, 0.08),
)
#: Colour of map cells with no share at all: segments lying wholly outside the world.
OUTSIDE_COLOUR: tuple[float, float, float] = (0.93, 0.93, 0.93)
_CLASS_NAMES = ("unknown", "free", "occupied", "ROI")
_DPI = 120


def _as_map(observation_map: torch.Tensor) -> torch.Tensor:
    """The map as float64 ``(D, 4, H, W)`` on the CPU; accepts ``(4 D, H, W)`` or ``(1, 4 D, H, W)``."""
    m = torch.as_tensor(observation_map).detach()
    if m.dim() == 4 and m.shape[0] == 1:
        m = m[0]
    if m.dim() != 3 or m.shape[0] == 0 or m.shape[0] % NUM_LABELS:
        raise ValueError(
            f"expected one observation map (4 * D, H, W) or (1, 4 * D, H, W), got shape {tuple(observation_map.shape)}"
        )
    channels, height, width = m.shape
    return m.to(device="cpu", dtype=torch.float64).reshape(channels // NUM_LABELS, NUM_LABELS, height, width)


def observation_map_rgb(observation_map: torch.Tensor, boost: float = 1.0) -> np.ndarray:
    """RGB images ``(D, H, W, 3)`` of a map ``(4 D, H, W)``, in the map's own row and column order.

    Each pixel is ``sum_k share_k * MAP_COLOURS[k]``. The shares are normalised first, so raw
    counts (the reference's maps) give the same picture; a pixel with no count at all gets
    :data:`OUTSIDE_COLOUR`.

    ``boost`` > 1 exaggerates the plant for the eye: the occupied and ROI shares are
    multiplied by it (together at most 1) and unknown and free shrink in proportion to make
    room. Plants are thin, so a segment of 40 cells rarely holds more than a few percent of
    them and, drawn true to share (``boost=1``), they hardly show.
    """
    if not (math.isfinite(boost) and boost >= 1.0):
        raise ValueError(f"boost must be a finite number >= 1, got {boost!r}")
    m = _as_map(observation_map)
    total = m.sum(dim=1, keepdim=True)
    share = m / total.clamp(min=1e-12)
    if boost > 1.0:
        solid = share[:, Label.OCCUPIED :].sum(dim=1, keepdim=True)
        light = share[:, : Label.OCCUPIED].sum(dim=1, keepdim=True)
        factor = torch.minimum(torch.full_like(solid, boost), 1.0 / solid.clamp(min=1e-12))
        rest = (1.0 - solid * factor).clamp(min=0.0) / light.clamp(min=1e-12)
        share = torch.cat((share[:, : Label.OCCUPIED] * rest, share[:, Label.OCCUPIED :] * factor), dim=1)
    colours = torch.tensor(MAP_COLOURS, dtype=torch.float64)  # (4, 3)
    rgb = torch.einsum("dkhw,kc->dhwc", share, colours)
    outside = (total[:, 0] <= 0)[..., None]
    rgb = torch.where(outside, torch.tensor(OUTSIDE_COLOUR, dtype=torch.float64), rgb)
    return rgb.clamp(0.0, 1.0).numpy()


def panorama_columns(width: int) -> np.ndarray:
    """Map column shown in each image column of :func:`plot_observation_map`'s panels.

    The panels read like a panorama: straight ahead (map column 0) in the middle, the
    camera's left on the left, behind at the edges. Image column ``c`` shows map column
    ``(width // 2 - c) mod width``.

    >>> panorama_columns(4).tolist()
    [2, 1, 0, 3]
    """
    return (width // 2 - np.arange(width)) % width


def _segment_titles(max_distance: float, segments: int) -> list[str]:
    """``"0.0–0.4 m"``... per segment: one decimal where that is exact for every bound, else two."""
    bounds = [max_distance * d / segments for d in range(segments + 1)]
    digits = 1 if all(abs(b - round(b, 1)) < 1e-9 for b in bounds) else 2
    return [f"{a:.{digits}f}–{b:.{digits}f} m" for a, b in itertools.pairwise(bounds)]


def _save(fig: Figure, path: str | Path | None) -> None:
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=_DPI)


def plot_observation_map(
    observation_map: torch.Tensor,
    path: str | Path | None = None,
    title: str | None = None,
    *,
    max_distance: float = 2.0,
    boost: float = 1.0,
    columns: int | None = None,
) -> Figure:
    """One environment's observation map, one panel per distance segment (the paper's Fig. 4).

    Args:
        observation_map: ``(4 * D, H, W)`` (or ``(1, 4 * D, H, W)``) shares, channel
            ``segment * 4 + label``, as :class:`~vpp.transforms.ObservationMap` writes them.
        path: where to write a PNG (``None``: no file).
        title: the figure's title.
        max_distance: the rays' length in metres, for the panels' distance ranges.
        boost: draw the occupied and ROI shares this many times stronger (see
            :func:`observation_map_rgb`); the legend says so when it is not 1.
        columns: panels per row (default: all ``D`` in one row). With fewer, the panels
            wrap onto more rows and the legend takes the first free slot.

    Returns:
        The figure: ``D`` image axes, panel ``d`` titled with segment ``d``'s distance
        range, x the azimuth in degrees (0 ahead, positive to the left, shown as a
        panorama, see :func:`panorama_columns`), y the polar angle (0 up, 180 down), and a
        legend of the class colours.
    """
    rgb = observation_map_rgb(observation_map, boost)
    segments, width = rgb.shape[0], rgb.shape[2]
    ncols = segments if columns is None else max(1, min(int(columns), segments))
    nrows = -(-segments // ncols)
    order = panorama_columns(width)
    step_az = 360.0 / width
    # Image column c shows map column order[c], centred on azimuth (W // 2 - c) * step: left is on the left.
    left = (width // 2) * step_az + step_az / 2
    extent = (left, left - 360.0, 180.0, 0.0)
    titles = _segment_titles(max_distance, segments)

    spare = nrows * ncols > segments
    fig = Figure(figsize=(2.7 * ncols + 0.5, 1.95 * nrows + (0.35 if spare else 0.7)), layout="constrained")
    FigureCanvasAgg(fig)
    grid = np.asarray(fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True))
    slots = list(grid.flat)
    for d, ax in enumerate(slots[:segments]):
        ax.imshow(rgb[d][:, order], extent=extent, origin="upper", interpolation="nearest", aspect="auto")
        ax.set_title(titles[d], fontsize=10)
        ax.set_xticks([120, 60, 0, -60, -120])
        ax.set_yticks([0, 90, 180])
        ax.tick_params(labelsize=8, labelbottom=True)
        ax.set_xlabel("azimuth [deg], + left", fontsize=9)
        if d % ncols == 0:
            ax.set_ylabel("polar [deg], 0 up", fontsize=9)
    handles = [Patch(facecolor=c, edgecolor="0.4", label=n) for c, n in zip(MAP_COLOURS, _CLASS_NAMES, strict=True)]
    if boost != 1.0:
        handles[Label.OCCUPIED].set_label(f"occupied (x{boost:g})")
        handles[Label.ROI].set_label(f"ROI (x{boost:g})")
    handles.append(Patch(facecolor=OUTSIDE_COLOUR, edgecolor="0.4", label="outside the world"))
    for ax in slots[segments:]:
        ax.set_axis_off()
    if spare:
        slots[segments].legend(handles=handles, loc="center", fontsize=9, frameon=False)
    else:
        fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=9, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    _save(fig, path)
    return fig


def _cell_centres(grid: LabelGrid, label: Label, limit: int, generator: torch.Generator) -> np.ndarray:
    """Centres ``(n, 3)`` in metres of at most ``limit`` cells of ``label``, drawn at random if more."""
    index = torch.nonzero(grid.labels.cpu() == label).to(torch.float64)
    if index.shape[0] > limit:
        index = index[torch.randperm(index.shape[0], generator=generator)[:limit]]
    origin = torch.tensor(grid.geometry.origin, dtype=torch.float64)
    return (origin + (index + 0.5) * grid.geometry.resolution).numpy()


def plot_trajectory(
    scene: Scene | LabelGrid,
    poses: torch.Tensor,
    path: str | Path | None = None,
    title: str | None = None,
    max_points: int = 20000,
    *,
    arrow_length: float | None = None,
) -> Figure:
    """A camera path through a scene in 3D (the paper's Fig. 7a).

    Args:
        scene: the scene (or just its ground truth): occupied cells are drawn as small
            green points, ROI cells as red ones.
        poses: ``(T, 6)`` x, y, z (m), yaw, pitch, roll (rad), in order.
        path: where to write a PNG (``None``: no file).
        title: the axes' title.
        max_points: at most this many occupied cells and this many ROI cells are drawn
            (a fixed-seed random subset where there are more).
        arrow_length: length in metres of the viewing-direction arrows (default: 5% of
            the world's longest side).

    Returns:
        The figure: one 3D axes spanning the world box at equal scale, the path as a line
        with a marker per pose, the start white and the end orange, and at each pose an
        arrow along the viewing direction ``(cos p cos y, cos p sin y, -sin p)`` (positive
        pitch looks down).
    """
    grid = scene.ground_truth if isinstance(scene, Scene) else scene
    pose = torch.as_tensor(poses).detach().to(device="cpu", dtype=torch.float64)
    if pose.dim() != 2 or pose.shape[-1] != 6 or pose.shape[0] == 0:
        raise ValueError(f"poses must be (T, 6) x, y, z, yaw, pitch, roll with T >= 1, got {tuple(pose.shape)}")
    lower = np.asarray(grid.geometry.origin, dtype=float)
    upper = np.asarray(grid.geometry.upper, dtype=float)
    size = upper - lower
    generator = torch.Generator().manual_seed(0)
    occupied = _cell_centres(grid, Label.OCCUPIED, max_points, generator)
    roi = _cell_centres(grid, Label.ROI, max_points, generator)

    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    ax.scatter(*occupied.T, s=1.0, c="#2e7d32", alpha=0.35, depthshade=False, linewidths=0, label="occupied")
    ax.scatter(*roi.T, s=3.0, c="#d32f2f", alpha=0.9, depthshade=False, linewidths=0, label="ROI")

    xyz = pose[:, :3].numpy()
    yaw, pitch = pose[:, 3].numpy(), pose[:, 4].numpy()
    view = np.stack((np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), -np.sin(pitch)), axis=-1)
    length = arrow_length if arrow_length is not None else 0.05 * float(size.max())
    ax.plot(*xyz.T, "-o", color="#1565c0", lw=1.2, ms=2.5, label="camera path")
    ax.quiver(*xyz.T, *view.T, length=length, color="#0d47a1", linewidths=0.8, arrow_length_ratio=0.3)
    ax.scatter(*xyz[0], s=70, c="white", edgecolors="black", depthshade=False, label="start", zorder=5)
    ax.scatter(*xyz[-1], s=70, c="#ff9800", edgecolors="black", depthshade=False, label="end", zorder=5)

    ax.set_xlim(lower[0], upper[0])
    ax.set_ylim(lower[1], upper[1])
    ax.set_zlim(lower[2], upper[2])
    ax.set_box_aspect(tuple(size))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    legend = ax.legend(loc="upper left", fontsize=8)
    for handle in legend.legend_handles[:2]:  # the cell points, too small and faint to read at their own size
        handle.set_sizes([25.0])
        handle.set_alpha(1.0)
    if title:
        ax.set_title(title)
    _save(fig, path)
    return fig


def episode_figures(
    out_dir: str | Path, steps: int = 40, seed: int = 0, *, map_boost: float = 1.0, map_columns: int | None = 3
) -> dict[str, Path]:
    """Plays ``steps`` random actions in the default world and writes both figures.

    Builds ``vpp.make_env(num_envs=1, seed=seed)`` (the paper's 4 m x 4 m x 1.5 m world;
    finding its observable cells takes a few seconds), draws the actions from a
    ``torch.Generator`` seeded with ``seed`` (the global RNG is untouched) and stops early
    if the episode ends. ``map_boost`` and ``map_columns`` are the map's ``boost`` and
    ``columns`` (:func:`plot_observation_map`; three columns read well on a page).

    Returns:
        The written files by name: ``"observation_map"`` (``out_dir / "observation_map.png"``,
        the last step's map) and ``"trajectory"`` (``out_dir / "trajectory.png"``, the path
        from the reset pose on).
    """
    from vpp.make import make_env  # the factory sits above the layers; import it only here

    out_dir = Path(out_dir)
    env = make_env(num_envs=1, seed=seed)
    generator = torch.Generator().manual_seed(seed)
    num_actions = int(env.action_spec.space.n)

    def random_policy(td: TensorDictBase) -> TensorDictBase:
        td.set("action", torch.randint(num_actions, td.batch_size, generator=generator))
        return td

    td = env.rollout(steps, policy=random_policy)
    poses = torch.cat((td["pose"][0, :1], td["next", "pose"][0]))
    taken = poses.shape[0] - 1
    coverage = float(td["next"][KEYS.roi_coverage][0, -1])
    scene = env.base_env.scene_of(0)
    paths = {"observation_map": out_dir / "observation_map.png", "trajectory": out_dir / "trajectory.png"}
    plot_observation_map(
        td["next", "observation_map"][0, -1],
        paths["observation_map"],
        title=f"observation map after {taken} random steps",
        boost=map_boost,
        columns=map_columns,
    )
    plot_trajectory(
        scene,
        poses,
        paths["trajectory"],
        title=f"random policy: {taken} steps, {coverage:.0%} of observable ROI found",
    )
    return paths
