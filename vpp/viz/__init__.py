"""Pictures of worlds, beliefs and camera paths (matplotlib, no display needed)."""

from vpp.viz.views import FOUND_COLOURS, LABEL_COLOURS, found_view, plot_demo, top_view

__all__ = ["FOUND_COLOURS", "LABEL_COLOURS", "found_view", "plot_demo", "top_view"]
