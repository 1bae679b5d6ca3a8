"""The Results page generator: clear errors on run directories without results."""

from __future__ import annotations

import pytest

from vpp.evaluation.report import results_page


def test_a_directory_without_results_is_named_in_the_error(tmp_path):
    with pytest.raises(ValueError, match=r"summary\.json does not exist"):
        results_page(tmp_path, out=tmp_path / "results.md")
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"summary\.json is not valid JSON"):
        results_page(tmp_path, out=tmp_path / "results.md")


def _comparison(run):
    import json

    summary = {
        "meta": {"episodes": 2, "steps": 5, "seed": 0, "command": "vpp-eval policy=random"},
        "policies": {
            "random": {
                "roi_coverage": 0.2,
                "roi_coverage_ci": 0.1,
                "occupied_coverage": 0.3,
                "occupied_coverage_ci": 0.1,
                "roi_auc": 0.1,
                "collisions": 1.0,
                "path_length_m": 3.0,
                "decision_ms": 0.1,
            }
        },
    }
    run.mkdir()
    (run / "summary.json").write_text(json.dumps(summary))
    return run


def test_a_stopped_training_run_is_described_from_its_last_checkpoint(tmp_path):
    import torch

    train = tmp_path / "train"
    (train / "checkpoints").mkdir(parents=True)
    (train / ".hydra").mkdir()
    (train / ".hydra" / "config.yaml").write_text("seed: 0\ntrain:\n  total_frames: 450000\n")
    (train / ".hydra" / "overrides.yaml").write_text("- experiment=paper\n")
    torch.save({"frames": 35000, "agent": {"episodes": 116}, "wall_s": 7000.0}, train / "checkpoints" / "last.pt")
    page = results_page(_comparison(tmp_path / "eval"), training=train, out=tmp_path / "site" / "results.md")
    text = page.read_text()
    assert "vpp-train experiment=paper" in text
    assert "35000 (stopped there: the run's budget was 450000" in text
    assert "- episodes: 116" in text and "- wall time (h): 1.94" in text
    assert "- frames per second (collection and learning): 5.0" in text  # its frames over its wall time


def _arm_run(run, labels, seed=0, covered=0.1):
    import json

    from vpp.evaluation.fruits import FRUIT_KEYS

    figures = {k: covered for k in FRUIT_KEYS} | {f"{k}_ci": 0.01 for k in FRUIT_KEYS}
    figures |= {"sim_time": 60.0, "collisions": 3.0}
    summary = {
        "meta": {"episodes": 2, "steps": 5, "seed": seed, "command": f"vpp-eval env=arm policy={labels[0]}"},
        "policies": {label: figures for label in labels},
    }
    run.mkdir()
    (run / "summary.json").write_text(json.dumps(summary))
    return run


def test_arm_runs_of_the_same_trials_are_joined_and_others_refused(tmp_path):
    old = _arm_run(tmp_path / "old", ["learned (eps 0.15)", "rvp"], covered=0.1)
    new = _arm_run(tmp_path / "new", ["learned (eps 0.15)", "learned (eps 0.15), masked"], covered=0.3)
    text = results_page(_comparison(tmp_path / "eval"), arm=[old, new], out=tmp_path / "r.md").read_text()
    arm = text.split("## The robot-arm experiment")[1]
    assert arm.count("| learned (eps 0.15) |") == 1 and "| learned (eps 0.15) | 0.300" in arm  # the new one
    assert "| rvp | 0.100" in arm and "| learned (eps 0.15), masked | 0.300" in arm
    assert "`vpp-eval env=arm policy=learned (eps 0.15)`, `vpp-eval env=arm policy=learned (eps 0.15)`" in arm
    other = _arm_run(tmp_path / "other", ["random"], seed=1)
    with pytest.raises(ValueError, match="ran other episodes"):
        results_page(tmp_path / "eval", arm=[old, other], out=tmp_path / "r.md")
