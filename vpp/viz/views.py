"""Top views of label grids and the demo figure.

>>> import torch
>>> labels = torch.ones(4, 3, 2, dtype=torch.uint8); labels[1, 1, 0] = 3
>>> top_view(labels).tolist()
[[1, 1, 1], [1, 3, 1], [1, 1, 1], [1, 1, 1]]
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure  # the object API: no pyplot state, no display needed

from vpp.world.grid import GridGeometry

#: Colours by label code: unknown grey, free near-white, occupied green, ROI red.
LABEL_COLOURS = ("#9e9e9e", "#f4f4f0", "#2e7d32", "#d32f2f")
#: Found-vs-missed view: unknown, known free, missed occupied, found occupied, missed ROI, found ROI.
FOUND_COLOURS = ("#9e9e9e", "#f4f4f0", "#a5d6a7", "#2e7d32", "#f8bbd0", "#d32f2f")


def top_view(labels: torch.Tensor) -> torch.Tensor:
    """``(X, Y)`` view from above: ROI over occupied over free over unknown along each column.

    Unknown shows only where nothing in the column is known.
    """
    rank = torch.tensor([0, 1, 2, 3], dtype=torch.uint8, device=labels.device)
    return rank[labels.long()].amax(dim=-1)


def found_view(truth: torch.Tensor, belief: torch.Tensor) -> torch.Tensor:
    """``(X, Y)`` codes of :data:`FOUND_COLOURS`: per column, the most interesting of found
    ROI, missed ROI, found occupied, missed occupied, known free, unknown."""
    known = belief != 0
    score = torch.zeros_like(truth)
    score = torch.where(known, torch.ones_like(score), score)
    for code, (label, found) in enumerate(((2, False), (2, True), (3, False), (3, True)), start=2):
        hit = (truth == label) & (known if found else ~known)
        score = torch.where(hit, torch.full_like(score, code), score)
    return score.amax(dim=-1)


def plot_demo(
    path: str | Path,
    geometry: GridGeometry,
    truth: torch.Tensor,
    belief: torch.Tensor,
    positions: torch.Tensor,
    yaws: torch.Tensor,
    coverage: dict[str, Sequence[float]],
    depth: torch.Tensor,
) -> Path:
    """The demo figure: truth and belief from above with the camera path, coverage, depth."""
    cmap = ListedColormap(LABEL_COLOURS)
    extent = (geometry.origin[0], geometry.upper[0], geometry.origin[1], geometry.upper[1])
    fig = Figure(figsize=(10, 9), layout="constrained")
    axes = fig.subplots(2, 2)
    views = (
        (axes[0, 0], top_view(truth), cmap, 3, "ground truth from above"),
        (axes[0, 1], found_view(truth, belief), ListedColormap(FOUND_COLOURS), 5, "found (dark) and missed (pale)"),
    )
    for ax, image, colours, vmax, title in views:
        pixels = image.T.cpu().numpy()
        ax.imshow(pixels, origin="lower", cmap=colours, vmin=0, vmax=vmax, extent=extent, interpolation="none")
        pos = positions.cpu().numpy()
        heading = yaws.cpu().numpy()
        ax.plot(pos[:, 0], pos[:, 1], "-", color="#1565c0", lw=1)
        ax.quiver(pos[:, 0], pos[:, 1], np.cos(heading), np.sin(heading), color="#1565c0", width=0.004, scale=25)
        ax.set_title(title)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    ax = axes[1, 0]
    for name, values in coverage.items():
        ax.plot(range(1, len(values) + 1), values, label=name)
    ax.set_ylim(0, 1)
    ax.set_xlabel("frame")
    ax.set_ylabel("coverage")
    ax.legend(loc="lower right")
    ax.set_title("coverage per frame")
    ax = axes[1, 1]
    image = ax.imshow(depth.cpu().numpy(), cmap="viridis")
    fig.colorbar(image, ax=ax, label="depth [m] (0: no return)")
    ax.set_title("last depth image")
    ax.set_axis_off()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    return path
