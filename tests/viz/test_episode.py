"""The episode figures: observation-map panels and the 3D camera path, drawn headless."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from matplotlib.image import AxesImage, imread

import vpp
from vpp.viz import (
    MAP_COLOURS,
    OUTSIDE_COLOUR,
    observation_map_rgb,
    panorama_columns,
    plot_observation_map,
    plot_trajectory,
)
from vpp.world import GridGeometry, Label, LabelGrid

SCENE = dict(world_size=[1.2, 1.2, 0.8], resolution=0.04, num_plants=1, wall_margin=0.1, plant_variants=2)


@pytest.fixture(scope="module")
def episode():
    env = vpp.make_env(num_envs=1, scene=SCENE, max_steps=10)
    td = env.rollout(5)
    return env, td


def _images(fig) -> list[AxesImage]:
    return [image for ax in fig.axes for image in ax.images]


def _distinct_colours(png: Path) -> int:
    pixels = imread(png)
    assert pixels.ndim == 3 and pixels.shape[0] > 100 and pixels.shape[1] > 100
    codes = np.round(pixels[..., :3] * 255).astype(np.uint32)  # one integer per RGB colour: a fast unique
    return len(np.unique(codes[..., 0] << 16 | codes[..., 1] << 8 | codes[..., 2]))


def test_figures_of_a_rollout(episode, tmp_path):
    env, td = episode
    observation_map = td["next", "observation_map"][0, -1]
    segments = observation_map.shape[0] // 4

    fig = plot_observation_map(observation_map, tmp_path / "map.png", title="last step")
    assert len(_images(fig)) == segments
    assert next(ax.get_title() for ax in fig.axes if ax.images) == "0.0–0.4 m"
    assert _distinct_colours(tmp_path / "map.png") > 10
    # A leading batch dimension of 1 gives the same panels.
    batched = plot_observation_map(observation_map[None])
    for a, b in zip(_images(fig), _images(batched), strict=True):
        np.testing.assert_array_equal(a.get_array(), b.get_array())

    scene = env.base_env.episode_scene(0).scene
    poses = torch.cat((td["pose"][0, :1], td["next", "pose"][0]))
    fig = plot_trajectory(scene, poses, tmp_path / "deep" / "path.png", title="path", max_points=300)
    (ax,) = fig.axes
    assert ax.name == "3d"
    upper = scene.ground_truth.geometry.upper
    assert ax.get_xlim() == pytest.approx((0.0, upper[0]))
    assert ax.get_zlim() == pytest.approx((0.0, upper[2]))
    assert _distinct_colours(tmp_path / "deep" / "path.png") > 10


def test_map_colours_by_share(tmp_path):
    D, H, W = 3, 4, 8
    m = torch.zeros(4 * D, H, W)
    m[Label.FREE] = 1.0  # segment 0: free everywhere ...
    m[Label.FREE, 1, 0] = 0.0
    m[Label.ROI, 1, 0] = 1.0  # ... but pure ROI in row 1, column 0 (straight ahead)
    m[4 + Label.OCCUPIED] = 0.5  # segment 1: half occupied, half unknown
    m[4 + Label.UNKNOWN] = 0.5
    # segment 2: all zero, outside the world

    fig = plot_observation_map(m, tmp_path / "hand.png", max_distance=3.0)
    images = _images(fig)
    assert len(images) == D
    assert [ax.get_title() for ax in fig.axes if ax.images] == ["0.0–1.0 m", "1.0–2.0 m", "2.0–3.0 m"]
    panel0 = np.asarray(images[0].get_array())
    ahead = int(np.nonzero(panorama_columns(W) == 0)[0][0])
    assert ahead == W // 2  # straight ahead is drawn in the middle
    np.testing.assert_allclose(panel0[1, ahead], MAP_COLOURS[Label.ROI])
    others = np.ones((H, W), dtype=bool)
    others[1, ahead] = False
    np.testing.assert_allclose(panel0[others], np.broadcast_to(MAP_COLOURS[Label.FREE], (H * W - 1, 3)))
    mixed = 0.5 * np.asarray(MAP_COLOURS[Label.OCCUPIED]) + 0.5 * np.asarray(MAP_COLOURS[Label.UNKNOWN])
    np.testing.assert_allclose(np.asarray(images[1].get_array()), np.broadcast_to(mixed, (H, W, 3)))
    np.testing.assert_allclose(np.asarray(images[2].get_array()), np.broadcast_to(OUTSIDE_COLOUR, (H, W, 3)))
    assert (tmp_path / "hand.png").is_file()


def test_map_rgb_normalises_counts_and_boosts_the_plant():
    counts = torch.zeros(4, 1, 2)
    counts[Label.FREE] = 30.0
    counts[Label.ROI] = 10.0  # raw counts, 25% ROI
    rgb = observation_map_rgb(counts)
    expected = 0.75 * np.asarray(MAP_COLOURS[Label.FREE]) + 0.25 * np.asarray(MAP_COLOURS[Label.ROI])
    np.testing.assert_allclose(rgb[0, 0, 0], expected)
    boosted = observation_map_rgb(counts, boost=2.0)  # ROI 50%, free the rest
    expected = 0.5 * np.asarray(MAP_COLOURS[Label.FREE]) + 0.5 * np.asarray(MAP_COLOURS[Label.ROI])
    np.testing.assert_allclose(boosted[0, 0, 0], expected)
    np.testing.assert_allclose(observation_map_rgb(counts, boost=100.0)[0, 0, 0], MAP_COLOURS[Label.ROI])


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="4 \\* D"):
        plot_observation_map(torch.zeros(6, 2, 2))
    with pytest.raises(ValueError, match="4 \\* D"):
        plot_observation_map(torch.zeros(2, 8, 2, 2))
    with pytest.raises(ValueError, match="boost"):
        observation_map_rgb(torch.zeros(4, 2, 2), boost=0.5)
    with pytest.raises(ValueError, match=r"\(T, 6\)"):
        plot_trajectory(_tiny_grid(), torch.zeros(3, 3))


def _tiny_grid() -> LabelGrid:
    labels = torch.ones(3, 3, 3, dtype=torch.uint8)
    labels[1, 1, 1] = Label.ROI
    return LabelGrid(labels, GridGeometry((0.0, 0.0, 0.0), 0.1, (3, 3, 3)))


def test_trajectory_of_a_bare_grid_draws_every_cell(tmp_path):
    grid = _tiny_grid()
    grid.labels[0, 0, 0] = Label.OCCUPIED
    poses = torch.tensor([[0.05, 0.05, 0.25, 0.0, 0.0, 0.0], [0.15, 0.05, 0.25, 0.5, 0.3, 0.0]])
    fig = plot_trajectory(grid, poses, tmp_path / "tiny.png")
    (ax,) = fig.axes
    occupied, roi = ax.collections[:2]
    np.testing.assert_allclose(np.asarray(occupied._offsets3d).T, [[0.05, 0.05, 0.05]])
    np.testing.assert_allclose(np.asarray(roi._offsets3d).T, [[0.15, 0.15, 0.15]])
    assert (tmp_path / "tiny.png").is_file()


def test_map_panels_wrap_onto_rows_with_the_legend_in_a_free_slot():
    m = torch.zeros(12, 2, 4)
    m[Label.FREE] = 1.0
    fig = plot_observation_map(m, columns=2)
    assert len(fig.axes) == 4 and len(_images(fig)) == 3
    titles = [ax.get_title() for ax in fig.axes if ax.images]
    assert titles == ["0.00–0.67 m", "0.67–1.33 m", "1.33–2.00 m"]
    assert fig.axes[3].get_legend() is not None and not fig.axes[3].axison
