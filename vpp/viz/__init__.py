"""Pictures of worlds, beliefs and camera paths (matplotlib, no display needed)."""

from vpp.viz.episode import (
    MAP_COLOURS,
    OUTSIDE_COLOUR,
    episode_figures,
    observation_map_rgb,
    panorama_columns,
    plot_observation_map,
    plot_trajectory,
)
from vpp.viz.training import plot_coverage_curves, plot_fruit_curves
from vpp.viz.views import FOUND_COLOURS, LABEL_COLOURS, found_view, plot_demo, top_view

__all__ = [
    "FOUND_COLOURS",
    "LABEL_COLOURS",
    "MAP_COLOURS",
    "OUTSIDE_COLOUR",
    "episode_figures",
    "found_view",
    "observation_map_rgb",
    "panorama_columns",
    "plot_coverage_curves",
    "plot_demo",
    "plot_fruit_curves",
    "plot_observation_map",
    "plot_trajectory",
    "top_view",
]
