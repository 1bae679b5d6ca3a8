"""ExplorationReward: each named term, weights, custom terms, errors."""

from __future__ import annotations

from typing import ClassVar

import pytest
import torch
from _transform_checks import PARALLEL_ONCE, TransformChecks, base_env, geometry
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs import Compose, ExcludeTransform, RewardScaling, TransformedEnv

from vpp.transforms import REWARD_TERMS, ExplorationReward, VisitMap, reward_term


def _outputs():
    return TensorDict(
        {
            "new_roi": torch.tensor([[2], [0]]),
            "new_occupied": torch.tensor([[5], [1]]),
            "new_free": torch.tensor([[100], [7]]),
            "new_visits": torch.tensor([[0], [3]]),
            "collision": torch.tensor([[False], [True]]),
        },
        batch_size=[2],
    )


@pytest.mark.parametrize(
    ("term", "expected"),
    [
        ("roi", [2, 0]),
        ("occupied", [5, 1]),
        ("free", [100, 7]),
        ("visit", [0, 3]),
        ("collision", [0, 1]),
        ("step", [1, 1]),
    ],
)
def test_each_builtin_term(term, expected):
    out = ExplorationReward({term: 2.0})(_outputs())
    assert out["reward"].squeeze(-1).tolist() == [2.0 * e for e in expected]
    assert out["reward_terms", term].squeeze(-1).tolist() == [2.0 * e for e in expected]


def test_paper_reward_is_the_weighted_sum():
    out = ExplorationReward({"roi": 200, "occupied": 1, "visit": 100})(_outputs())
    assert out["reward"].squeeze(-1).tolist() == [405.0, 301.0]
    scaled = ExplorationReward({"roi": 200, "occupied": 1, "visit": 100}, scale=0.01)(_outputs())
    torch.testing.assert_close(scaled["reward"], out["reward"] * 0.01)


def test_custom_term_by_function_and_by_import_path(tmp_path, monkeypatch):
    @reward_term("free_squared")
    def free_squared(td):
        return td["new_free"].float() ** 2

    try:
        out = ExplorationReward({"free_squared": 1.0, "roi": {"weight": 1.0}})(_outputs())
        assert out["reward"].squeeze(-1).tolist() == [10002.0, 49.0]
    finally:
        REWARD_TERMS.pop("free_squared")
    (tmp_path / "my_rewards.py").write_text("def busy(td):\n    return td['new_free'].float() / 10\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    out = ExplorationReward({"busy": {"weight": -1.0, "fn": "my_rewards:busy"}})(_outputs())
    torch.testing.assert_close(out["reward"].squeeze(-1), torch.tensor([-10.0, -0.7]))


def test_errors_name_the_term():
    with pytest.raises(ValueError, match="unknown reward term 'curiosity'"):
        ExplorationReward({"curiosity": 1.0})
    with pytest.raises(ValueError, match="cannot import fn 'nowhere:fn'"):
        ExplorationReward({"x": {"weight": 1.0, "fn": "nowhere:fn"}})
    with pytest.raises(ValueError, match="expected keys"):
        ExplorationReward({"roi": {"wieght": 1.0}})
    bad = ExplorationReward({"flat": {"weight": 1.0, "fn": lambda td: td["new_roi"].flatten()}})
    with pytest.raises(ValueError, match="returned shape"):
        bad(_outputs())


# ---------------------------------------------------------------- TorchRL's per-transform checklist

#: The paper's weights, and a cost for refused moves: every term the env and VisitMap write.
TERMS = {"roi": 200.0, "occupied": 1.0, "visit": 100.0, "collision": -1.0}


def _weighted(td: TensorDict, terms: dict[str, float] = TERMS) -> torch.Tensor:
    """The reward of a step's outputs, written out: weight times each count."""
    keys = {"roi": "new_roi", "occupied": "new_occupied", "visit": "new_visits", "collision": "collision"}
    return sum(weight * td[keys[name]].float() for name, weight in terms.items())


class TestExplorationRewardChecks(TransformChecks):
    """ExplorationReward reads the counts of one step's outputs; its "visit" term needs
    VisitMap before it, as in make_env."""

    not_applicable: ClassVar[dict[str, str]] = {
        "test_parallel_trans_env_check": PARALLEL_ONCE,
        "test_trans_parallel_env_check": PARALLEL_ONCE,
        "test_transform_model": "the reward feeds the loss, not a network",
        "test_transform_inverse": "it writes the reward and its terms only: no in_keys_inv, nothing to invert",
    }

    @classmethod
    def make_transform(cls, geometry):
        return ExplorationReward(TERMS)

    @classmethod
    def before(cls, geometry):
        return [VisitMap(geometry, block_cells=4)]  # the "visit" term's new_visits

    def test_transform_no_env(self):
        """A nested batch (2, 1), as a SerialEnv of P3D envs has: the reward in its shape."""
        nested = _outputs().unsqueeze(1)
        out = ExplorationReward({"roi": 200, "occupied": 1, "visit": 100})(nested)
        assert out["reward"].shape == (2, 1, 1) and out["reward"].flatten().tolist() == [405.0, 301.0]
        assert out["reward_terms", "visit"].flatten().tolist() == [0.0, 300.0]

    def test_transform_compose(self):
        """Inside a Compose, before TorchRL's RewardScaling: the sum is scaled, the logged terms are not."""
        out = Compose(ExplorationReward({"roi": 200, "occupied": 1}), RewardScaling(loc=0.0, scale=0.5))(_outputs())
        assert out["reward"].squeeze(-1).tolist() == [0.5 * 405.0, 0.5 * 1.0]
        assert out["reward_terms", "roi"].squeeze(-1).tolist() == [400.0, 0.0]

    def test_transform_env(self):
        env = TransformedEnv(base_env(2), self.with_prerequisites(geometry()))
        torch.manual_seed(0)
        td = env.reset()
        assert all((td["reward_terms", name] == 0).all() for name in TERMS)  # a reset pays nothing
        rewards = []
        for _ in range(4):
            td = env.rand_step(td)
            step = td["next"]
            assert torch.equal(step["reward"], _weighted(step))
            for name in TERMS:
                assert torch.equal(step["reward_terms", name], _weighted(step, {name: TERMS[name]}))
            rewards.append(step["reward"])
            td = step
        assert torch.cat(rewards).abs().sum() > 0  # the walk found something, so the checks bite

    def test_transform_rb(self):
        """Relabelling a buffer of step outputs: the reward made at sampling time is the one the
        env paid with the same weights, and other weights relabel it."""
        torch.manual_seed(0)
        env = TransformedEnv(base_env(2), Compose(ExcludeTransform("belief"), self.with_prerequisites(geometry())))
        steps = env.rollout(5, break_when_any_done=False)["next"].reshape(-1)
        stored = steps.exclude("reward", "reward_terms").set("online_reward", steps["reward"])
        assert stored["online_reward"].abs().sum() > 0
        same = ReplayBuffer(storage=LazyTensorStorage(10), transform=ExplorationReward(TERMS))
        same.extend(stored)
        sample = same.sample(6)
        assert torch.equal(sample["reward"], sample["online_reward"])
        other = ReplayBuffer(storage=LazyTensorStorage(10), transform=ExplorationReward({"roi": 1.0, "step": -1.0}))
        other.extend(stored)
        sample = other.sample(6)
        assert torch.equal(sample["reward"], sample["new_roi"].float() - 1.0)
