"""The pretrained policy that ships with vpp (vpp.pretrained): it installs with the package,
acts on make_env outputs, beats random, refuses envs it does not fit, and round-trips
through export from a training checkpoint."""

from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

import vpp
from vpp.agents.baselines import make_policy
from vpp.agents.checkpoint import load_actor
from vpp.envs.keys import KEYS
from vpp.evaluate import run
from vpp.evaluation.runner import run_episodes
from vpp.make import qnet_from_config
from vpp.pretrained import FORMAT, env_settings, export_policy, load_pretrained, read_policy, shipped_path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
#: What vpp-eval records of the policy a learned row came from (vpp.pretrained.training_facts).
_FACTS = ("frames", "episodes", "wall_s", "machine", "command")
TINY = {"world_size": [1.5, 1.5, 1.0], "resolution": 0.05, "num_plants": 1}


def test_the_shipped_policy_is_package_data_small_and_complete():
    path = shipped_path()
    assert path == ROOT / "vpp" / "data" / "pretrained_policy.pt"  # an editable install reads the checkout
    package_data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert any(path.match(f"vpp/{pattern}") for pattern in package_data["vpp"])
    assert path.stat().st_size < 10 * 2**20
    policy = read_policy()
    assert policy["format"] == FORMAT and policy["num_actions"] == 10
    assert policy["inputs"] == {"observation_map": [20, 18, 36], "pose_history": [5, 8]}  # with the absolute pose
    assert env_settings()["pose_absolute"] is True
    assert policy["trained"]["frames"] > 0 and policy["trained"]["wall_s"] > 0
    assert policy["figures"]["policies"], "the figures it reached ship with it"


def test_it_acts_on_make_env_outputs_choosing_only_allowed_actions():
    env = vpp.make_env(num_envs=2, scene=TINY, max_steps=20, seed=3, **env_settings())
    policy = vpp.load_pretrained(env)  # trained masked: masked where the env writes action_mask
    td = env.rollout(20, policy)
    chosen = td["action_mask"].gather(-1, td["action"].unsqueeze(-1))
    assert td["action"].shape == (2, 20) and bool(chosen.all())
    assert not bool(td["next", KEYS.collision].any())


def test_it_beats_random_on_a_small_seeded_evaluation():
    # The default task's world, the one it trained on; the same three scenes and starts for both.
    figures = {}
    for name in ("learned", "random"):
        env = vpp.make_env(num_envs=3, max_steps=60, scene_pool=None, seed=11, **env_settings())
        policy = load_pretrained(env) if name == "learned" else make_policy("random", env, seed=0)
        figures[name] = float(run_episodes(env, policy, 60)["roi_observable"][:, -1].mean())
    assert figures["learned"] > figures["random"] + 0.05, figures


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (
            {"observation_map": {"segments": 4}},
            r"'observation_map' of shape \(20, 18, 36\), this env writes \(16, 18, 36\)",
        ),
        ({"pose_history": 3}, r"'pose_history' of shape \(5, 8\), this env writes \(3, 8\)"),
        ({"pose_absolute": False}, r"'pose_history' of shape \(5, 8\), this env writes \(5, 6\)"),
        ({"actions": {"roll": True}}, r"among 10 actions, this env has 12"),
    ],
)
def test_an_env_with_other_inputs_or_actions_is_refused_naming_what_differs(settings, message):
    env = vpp.make_env(num_envs=1, scene=TINY, **{**env_settings(), **settings})
    with pytest.raises(ValueError, match=message) as error:
        load_pretrained(env)
    assert "pretrained_policy.pt does not fit this env" in str(error.value)
    assert '"segments": 5' in str(error.value)  # the settings it trained with, to set them back


def test_a_file_that_is_no_policy_file_is_refused_naming_it(tmp_path):
    env = vpp.make_env(num_envs=1, scene=TINY)
    with pytest.raises(ValueError, match="does not exist"):
        load_pretrained(env, tmp_path / "missing.pt")
    other = tmp_path / "other.pt"
    torch.save({"format": "something else"}, other)
    with pytest.raises(ValueError, match=rf"{other} is not a vpp-policy/1 policy file"):
        load_pretrained(env, other)
    partial = tmp_path / "partial.pt"
    torch.save({k: v for k, v in read_policy().items() if k != "network"}, partial)
    with pytest.raises(ValueError, match=r"partial\.pt lacks network \(the network config group"):
        load_pretrained(env, partial)


def test_a_policy_file_is_read_once_per_version(tmp_path, monkeypatch):
    """An evaluation asks for the file once per epsilon and mask; it is read from disk once,
    and again only when the file changes."""
    path = tmp_path / "policy.pt"
    torch.save(read_policy(), path)
    loads = []
    real_load = torch.load
    monkeypatch.setattr(torch, "load", lambda *a, **k: loads.append(a[0]) or real_load(*a, **k))
    env = vpp.make_env(num_envs=1, scene=TINY, **env_settings())
    for epsilon in (0.0, 0.15):
        load_pretrained(env, path, epsilon=epsilon)
    assert len(loads) == 1
    changed = read_policy(path)
    changed["frames"] = 1
    torch.save(changed, path)
    assert read_policy(path)["frames"] == 1
    assert len(loads) == 2


# ------------------------------------------------- a policy file exported from a training run


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """A 40-frame masked vpp-train run's last checkpoint, its config saved where Hydra saves it."""
    from vpp.train import run as train

    with initialize_config_module("vpp.conf", version_base="1.3"):
        cfg = compose("train", overrides=["experiment=smoke", "train.total_frames=40", "eval.steps=3"])
    run_dir = tmp_path_factory.mktemp("train")
    (run_dir / ".hydra").mkdir()
    (run_dir / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    train(cfg, run_dir)
    return run_dir / "checkpoints" / "last.pt"


def test_an_exported_policy_acts_as_its_checkpoint_does(checkpoint, tmp_path):
    figures = {"meta": {"episodes": 2}, "policies": {"learned": {"roi_coverage": 0.5}}}
    out = export_policy(checkpoint, tmp_path / "policy.pt", figures, command="vpp-train experiment=smoke")
    assert [p.name for p in tmp_path.iterdir()] == ["policy.pt"]  # written atomically: no temporary left
    policy = read_policy(out)
    assert policy["figures"] == figures and policy["trained"]["frames"] == 40 and policy["action_mask"]
    env = vpp.make_env(num_envs=2, scene=TINY, seed=5)
    td = env.reset()
    exported = load_pretrained(env, out)(td.clone())["action_value"]
    saved = OmegaConf.load(checkpoint.parent.parent / ".hydra" / "config.yaml")
    qnet = qnet_from_config(saved.network, env)
    original = load_actor(checkpoint, qnet, list(qnet.in_keys), 10, action_mask=True)(td.clone())["action_value"]
    torch.testing.assert_close(exported, original)


def _eval_cfg(*overrides):
    with initialize_config_module("vpp.conf", version_base="1.3"):
        return compose("evaluate", overrides=["scene=small", "episodes=2", "steps=4", *overrides])


def test_vpp_eval_evaluates_the_shipped_policy_by_name(tmp_path):
    cfg = _eval_cfg("policy=[learned,random]", "checkpoint=pretrained", "env.pose_absolute=true", "epsilon=[0,0.15]")
    summary = run(cfg, tmp_path)
    assert list(summary["policies"]) == ["learned, masked", "learned (eps 0.15), masked", "random"]
    trained = read_policy()["trained"]
    assert summary["meta"]["checkpoint"] == {"source": "pretrained", **{k: trained[k] for k in _FACTS}}


def test_vpp_eval_refuses_a_checkpoint_that_does_not_fit_the_env(checkpoint, tmp_path):
    cfg = _eval_cfg("policy=learned", f"checkpoint={checkpoint}", "env.observation_map.segments=4")
    with pytest.raises(ValueError, match=r"last\.pt does not fit this env: it reads 'observation_map' of shape"):
        run(cfg, tmp_path)


def test_the_readmes_pretrained_command_runs(tmp_path):
    # The README's command, shrunk to a tiny world: its overrides compose and evaluate as written.
    readme = (ROOT / "README.md").read_text().split("\n## A pretrained policy\n", 1)[1].split("\n## ", 1)[0]
    (command,) = re.findall(r"```bash\n(.*?)\n```", readme, flags=re.S)
    program, *overrides = shlex.split(command)
    assert program == "vpp-eval" and "checkpoint=pretrained" in overrides
    with initialize_config_module("vpp.conf", version_base="1.3"):
        cfg = compose("evaluate", overrides=[*overrides, "scene=small", "episodes=2", "steps=3", "progress=false"])
    summary = run(cfg, tmp_path)
    assert list(summary["policies"]) == ["learned, masked", "rvp", "random"]
