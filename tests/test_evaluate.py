"""vpp-eval: same episodes for every policy; a smoke evaluation writes every output."""

from __future__ import annotations

import json

import pytest
import torch
from hydra import compose, initialize_config_module

import vpp
from vpp.agents.baselines import make_policy
from vpp.evaluate import run
from vpp.evaluation.runner import run_episodes

TINY = {"world_size": [1.6, 1.6, 1.0], "resolution": 0.04, "num_plants": 2, "min_spacing": 0.1, "wall_margin": 0.05}
TINY["plant_variants"] = 2


def test_same_seed_gives_identical_episodes_to_different_policies():
    envs = [vpp.make_env(num_envs=3, scene=TINY, max_steps=10, seed=7) for _ in range(2)]
    starts = [env.reset() for env in envs]
    torch.testing.assert_close(starts[0]["pose"], starts[1]["pose"])
    torch.testing.assert_close(starts[0]["observation_map"], starts[1]["observation_map"])
    seeds = [[env.base_env.episode_scene(b).seed for b in range(3)] for env in envs]
    assert seeds[0] == seeds[1]
    a = run_episodes(envs[0], make_policy("random", envs[0], seed=0), 5)
    b = run_episodes(envs[1], make_policy("perimeter", envs[1], seed=0), 5)
    assert a["roi_observable"].shape == b["roi_observable"].shape == (3, 5)


def _cfg(*overrides):
    with initialize_config_module("vpp.conf", version_base="1.3"):
        return compose("evaluate", overrides=["scene=small", "episodes=2", "steps=6", *overrides])


def test_smoke_evaluation_writes_csv_json_table_and_plots(tmp_path):
    summary = run(_cfg("policy=[random,perimeter,greedy_gain]"), tmp_path)
    assert set(summary["policies"]) == {"random", "perimeter", "greedy_gain"}
    saved = json.loads((tmp_path / "summary.json").read_text())
    for values in saved["policies"].values():
        for key in ("roi_coverage", "occupied_coverage", "roi_coverage_ci", "occupied_coverage_ci", "roi_auc"):
            assert key in values
    rows = (tmp_path / "steps.csv").read_text().splitlines()
    assert rows[0].startswith("policy,episode,step") and len(rows) == 1 + 3 * 2 * 6
    assert "| greedy_gain |" in (tmp_path / "results.md").read_text()
    for png in ("coverage.png", "trajectory.png", "observation_map.png"):
        assert (tmp_path / png).stat().st_size > 5_000, png


def test_learned_policy_from_a_training_checkpoint(tmp_path):
    from vpp.train import run as train

    with initialize_config_module("vpp.conf", version_base="1.3"):
        unmasked = ["experiment=smoke", "train.total_frames=40", "eval.steps=3", "agent.action_mask=false"]
        train_cfg = compose("train", overrides=unmasked)
    run_dir = tmp_path / "train"
    (run_dir / ".hydra").mkdir(parents=True)
    (run_dir / ".hydra" / "config.yaml").write_text(__import__("omegaconf").OmegaConf.to_yaml(train_cfg))
    train(train_cfg, run_dir)
    ckpt = run_dir / "checkpoints" / "last.pt"
    summary = run(_cfg("policy=learned", f"checkpoint={ckpt}", "epsilon=[0,0.15]"), tmp_path / "eval")
    assert list(summary["policies"]) == ["learned", "learned (eps 0.15)"]
    # masked: only actions that change the pose, so the env refuses nothing
    both = ("policy=learned", f"checkpoint={ckpt}", "action_mask=[false,true]", "epsilon=[0,0.15]", "steps=12")
    masked = run(_cfg(*both), tmp_path / "masked")
    expected = ["learned", "learned, masked", "learned (eps 0.15)", "learned (eps 0.15), masked"]
    assert list(masked["policies"]) == expected
    assert masked["policies"]["learned, masked"]["collisions"] == 0
    # the epsilon-greedy noise is the seed's too: the same figures whatever ran before
    alone = run(_cfg("policy=learned", f"checkpoint={ckpt}", "epsilon=0.15", "steps=12"), tmp_path / "alone")
    key = "learned (eps 0.15)"
    timing = ("decision_ms", "decision_ms_ci")
    same = [k for k in masked["policies"][key] if k not in timing]
    assert same and all(alone["policies"][key][k] == masked["policies"][key][k] for k in same)
    # the same P3D checkpoint drives the robot arm: the same network inputs, the same actions
    arm = ["env=arm", "env.arm.resolution=0.04", "env.arm.image=[16,12]", "episodes=1", "steps=3"]
    on_arm = run(_cfg("policy=learned", f"checkpoint={ckpt}", *arm), tmp_path / "arm")
    assert list(on_arm["policies"]) == ["learned"] and "fruit_covered_volume" in on_arm["policies"]["learned"]
    with pytest.raises(ValueError, match="has no 'action_mask'"):
        run(_cfg("policy=learned", f"checkpoint={ckpt}", "action_mask=true", *arm), tmp_path / "arm_masked")
    masked_arm = (*arm, "env.arm.action_mask=true", "action_mask=true")
    on_arm = run(_cfg("policy=learned", f"checkpoint={ckpt}", *masked_arm), tmp_path / "arm_masked")
    assert on_arm["policies"]["learned, masked"]["collisions"] == 0  # the exact mask: nothing refused
    # the generalisation study: the same policy on scenes of 1 and 2 plants, one table
    study = run(_cfg("policy=[learned,random]", f"checkpoint={ckpt}", "plants=[1,2]"), tmp_path / "study")
    assert set(study["generalisation"]) == {"learned", "random"}
    assert set(study["generalisation"]["learned"]) == {"1", "2"}
    for n in (1, 2):
        per_count = json.loads((tmp_path / "study" / f"plants_{n}" / "summary.json").read_text())
        assert per_count["meta"]["plants"] == n
        figures = study["generalisation"]["random"][str(n)]
        assert figures["roi_coverage"] == per_count["policies"]["random"]["roi_coverage"]
    table = (tmp_path / "study" / "generalisation.md").read_text()
    with pytest.raises(ValueError, match="plants"):
        run(_cfg("policy=random", "plants=[0]"), tmp_path / "bad")
    with pytest.raises(ValueError, match="action_mask"):
        run(_cfg("policy=learned", f"checkpoint={ckpt}", "action_mask=sometimes"), tmp_path / "bad")
    with pytest.raises(ValueError, match="epsilon"):
        run(_cfg("policy=learned", f"checkpoint={ckpt}", "epsilon=[0,1.5]"), tmp_path / "bad")
    # the docs' Results page from these runs: the numbers and the commands that made them
    from vpp.evaluation.report import results_page

    page = results_page(tmp_path / "eval", study=tmp_path / "study", training=run_dir, out=tmp_path / "site" / "r.md")
    text = page.read_text()
    learned = summary["policies"]["learned (eps 0.15)"]
    assert f"| learned (eps 0.15) | {learned['roi_coverage']:.3f} ± {learned['roi_coverage_ci']:.3f}" in text
    assert "0.73 / 0.85" in text and "| paper (learned, eps 0.15) | 0.745 |" not in text  # counts 1, 2: no paper
    assert "`vpp-eval`" in text and "frames (environment steps): 40" in text
    assert (tmp_path / "site" / "images" / "results" / "coverage.png").stat().st_size > 5_000
    assert "| policy | 1 plant | 2 plants |" in table and "| learned |" in table
    masked_page = results_page(tmp_path / "masked", out=tmp_path / "site" / "masked.md").read_text()
    assert "| learned (eps 0.15), masked |" in masked_page and "*masked*: the same network" in masked_page


def test_vpp_eval_runs_in_the_robot_arm_env(tmp_path):
    arm = ["env=arm", "env.arm.resolution=0.04", "env.arm.image=[16,12]", "episodes=1", "steps=3"]
    summary = run(_cfg("policy=[random,rvp]", *arm), tmp_path)
    random = summary["policies"]["random"]
    assert 0.0 <= random["occupied_coverage"] <= 1.0
    for key in ("fruit_covered_volume", "fruit_roi_percentage", "fruit_true_roi_keys", "sim_time"):
        assert key in random and key in summary["policies"]["rvp"]  # the fruit metrics, per step
    header = (tmp_path / "steps.csv").read_text().splitlines()[0]
    assert header.endswith("sim_time,fruit_covered_volume,fruit_roi_percentage,fruit_true_roi_keys")
    for png in ("trajectory.png", "fruits.png"):
        assert (tmp_path / png).stat().st_size > 5_000
    with pytest.raises(ValueError, match="needs a P3D env"):
        run(_cfg("policy=perimeter", *arm), tmp_path / "perimeter")
    from vpp.evaluation.report import results_page

    page = results_page(tmp_path, out=tmp_path / "site" / "results.md", arm=tmp_path).read_text()
    assert "## The robot-arm experiment" in page and "| rvp |" in page
    assert (tmp_path / "site" / "images" / "results" / "fruits.png").is_file()
