"""ExplorationReward: each named term, weights, custom terms, errors."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from vpp.transforms import REWARD_TERMS, ExplorationReward, reward_term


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
