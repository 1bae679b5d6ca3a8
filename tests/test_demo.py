"""The README's main job (``vpp-demo``) composes its config, runs, and writes its outputs."""

from __future__ import annotations

import json

import pytest
from hydra import compose, initialize_config_module
from PIL import Image

from vpp.demo import run_demo


@pytest.mark.parametrize("mode", ["ideal", "probabilistic"])
def test_demo_writes_a_figure_and_a_summary(tmp_path, mode):
    with initialize_config_module(config_module="vpp.conf", version_base="1.3"):
        cfg = compose(
            config_name="demo",
            overrides=["scene=small", "steps=6", f"sensor.belief_mode={mode}", "observability=true"],
        )
    summary = run_demo(cfg, tmp_path)
    figure = tmp_path / "demo.png"
    assert figure.is_file() and Image.open(figure).size[0] > 400
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    assert summary["frames"] == 6 and summary["plants"] == 2
    for key in ("ROI (all)", "occupied (all)", "ROI (observable)", "occupied (observable)"):
        assert 0.0 < summary[key] <= 1.0
    # Observable cells are a subset of all cells, so their coverage is at least as high.
    assert summary["ROI (observable)"] >= summary["ROI (all)"]
    assert summary["occupied (observable)"] >= summary["occupied (all)"]
