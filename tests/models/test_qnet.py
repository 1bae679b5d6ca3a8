"""The Q-network of conf/network/: shapes, parameter count, circular azimuth, the LSTM, custom modules."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml
from omegaconf import OmegaConf
from tensordict.nn import TensorDictModule

import vpp
from vpp.models import OModule, QNetwork, TModule, build_qnet

CONF = Path(__file__).resolve().parents[2] / "conf" / "network"
SHAPES = {"observation_map": (20, 18, 36), "pose_history": (5, 6)}
NUM_ACTIONS = 10
#: The paper's O + T network (conf/network/ot.yaml), counted by hand: O 1,072,276, T 101,760, head 8,906.
OT_PARAMETERS = 1_182_942


def _network(name: str) -> dict:
    return yaml.safe_load((CONF / f"{name}.yaml").read_text())


def _inputs(qnet: QNetwork, *batch: int) -> list[torch.Tensor]:
    return [torch.rand(*batch, *SHAPES[key]) for key in qnet.in_keys]


@pytest.mark.parametrize(
    ("name", "in_keys"),
    [("ot", ["observation_map", "pose_history"]), ("o", ["observation_map"]), ("t", ["pose_history"])],
)
def test_variants_build_and_keep_leading_dims(name, in_keys):
    cfg = _network(name)
    qnet = build_qnet(cfg["modules"], SHAPES, NUM_ACTIONS, head=cfg["head"])
    assert qnet.in_keys == list(in_keys)
    assert qnet(*_inputs(qnet, 3)).shape == (3, NUM_ACTIONS)
    assert qnet(*_inputs(qnet, 2, 4)).shape == (2, 4, NUM_ACTIONS)


def test_ot_has_the_papers_size_and_builds_from_omegaconf_too():
    cfg = _network("ot")
    qnet = build_qnet(cfg["modules"], SHAPES, NUM_ACTIONS, head=cfg["head"])
    count = sum(p.numel() for p in qnet.parameters())
    assert 1_100_000 <= count <= 1_300_000
    assert count == OT_PARAMETERS
    o = qnet.blocks["o"]
    assert o.conv_out_shape == (48, 4, 9) and o.fc[0].in_features == 1728
    dict_config = OmegaConf.create(cfg)  # what the trainer passes: DictConfig and ListConfig values
    from_omegaconf = build_qnet(dict_config.modules, SHAPES, NUM_ACTIONS, head=dict_config.head)
    assert [p.shape for p in from_omegaconf.parameters()] == [p.shape for p in qnet.parameters()]


@pytest.mark.parametrize("circular", [True, False])
def test_rolling_the_azimuth_rolls_the_conv_features(circular):
    torch.manual_seed(0)
    o = OModule(SHAPES["observation_map"], circular_azimuth=circular)
    x = torch.rand(2, *SHAPES["observation_map"])
    shift = o.convs[0].stride[1] ** len(o.convs)  # 4 input columns: one column of the conv output
    with torch.no_grad():
        rolled = o.features(torch.roll(x, shift, dims=-1))
        expected = torch.roll(o.features(x), 1, dims=-1)
    assert torch.allclose(rolled, expected, atol=1e-5) is circular


def test_t_module_depends_on_every_step_and_their_order():
    torch.manual_seed(0)
    t = TModule(SHAPES["pose_history"])
    x = torch.randn(4, *SHAPES["pose_history"])
    with torch.no_grad():
        out = t(x)
        assert not torch.allclose(t(x[:, [1, 0, 2, 3, 4]]), out)  # order matters
        assert not torch.allclose(t(x.flip(-2)), out)
        for step in range(x.shape[-2]):
            changed = x.clone()
            changed[:, step] += 0.5
            assert not torch.allclose(t(changed), out), f"step {step} does not reach the output"


CUSTOM = """
import torch
from torch import nn


class PoseMLP(nn.Module):
    in_key = "pose_history"  # no out_features: QNetwork finds it with a dry run

    def __init__(self, in_shape, hidden=16):
        super().__init__()
        self.net = nn.Sequential(nn.Flatten(), nn.Linear(in_shape[0] * in_shape[1], hidden), nn.ReLU())

    def forward(self, x):
        return self.net(x)
"""


def test_custom_module_by_target(tmp_path, monkeypatch):
    (tmp_path / "vpp_test_custom_nets.py").write_text(CUSTOM)
    monkeypatch.syspath_prepend(str(tmp_path))
    spec = {"o": _network("o")["modules"]["o"], "mine": {"_target_": "vpp_test_custom_nets.PoseMLP", "hidden": 8}}
    qnet = build_qnet(spec, SHAPES, NUM_ACTIONS, head=[32, 16])
    assert qnet.in_keys == ["observation_map", "pose_history"]
    assert type(qnet.blocks["mine"]).__name__ == "PoseMLP"
    linears = [m for m in qnet.head if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(64 + 8, 32), (32, 16), (16, NUM_ACTIONS)]
    assert qnet(*_inputs(qnet, 3)).shape == (3, NUM_ACTIONS)
    assert qnet(*_inputs(qnet, 2, 4)).shape == (2, 4, NUM_ACTIONS)


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ({"x": {}}, "unknown network module 'x'"),
        ({"o": {"kernal_size": 3}}, "network module 'o'.*kernal_size"),
        ({"t": {"_target_": "vpp.models.NoSuchModule"}}, "network module 't'.*NoSuchModule"),
        ({"t": {"_target_": "no_such_package.Module"}}, "network module 't'"),
    ],
)
def test_bad_spec_names_the_module(spec, match):
    with pytest.raises(ValueError, match=match):
        build_qnet(spec, SHAPES, NUM_ACTIONS)


def test_wrapped_as_tensordict_module_on_the_env():
    env = vpp.make_env(
        num_envs=2,
        scene=dict(world_size=[1.2, 1.2, 0.8], resolution=0.04, num_plants=1, wall_margin=0.1, plant_variants=2),
    )
    td = env.reset()
    cfg = _network("ot")
    shapes = {key: td[key].shape[td.batch_dims :] for key in SHAPES}
    qnet = build_qnet(cfg["modules"], shapes, env.action_spec.space.n, head=cfg["head"])
    policy = TensorDictModule(qnet, in_keys=qnet.in_keys, out_keys=["action_value"])
    assert policy(td)["action_value"].shape == (2, NUM_ACTIONS)


def test_padding_is_zeros_on_the_polar_axis_and_circular_on_the_azimuth():
    torch.manual_seed(1)
    o = OModule(SHAPES["observation_map"])
    x = torch.rand(2, *SHAPES["observation_map"])
    reference = x
    with torch.no_grad():
        for conv in o.convs:  # the padding written out: wrap the azimuth, then zeros above and below
            padded = torch.nn.functional.pad(reference, (1, 1, 0, 0), mode="circular")
            padded = torch.nn.functional.pad(padded, (0, 0, 1, 1))
            reference = torch.relu(torch.nn.functional.conv2d(padded, conv.weight, conv.bias, stride=conv.stride))
        torch.testing.assert_close(o.features(x), reference, rtol=1e-5, atol=1e-6)


def test_counts_and_shares_give_the_same_q_values_and_bf16_keeps_them_float32():
    from vpp.transforms import shares_from_counts

    torch.manual_seed(2)
    qnet = build_qnet({"o": {}, "t": {}}, SHAPES, NUM_ACTIONS)
    counts = torch.randint(0, 40, (3, *SHAPES["observation_map"]), dtype=torch.uint8)
    history = torch.randn(3, *SHAPES["pose_history"])
    with torch.no_grad():
        exact = qnet(shares_from_counts(counts), history)
        assert torch.equal(qnet(counts, history), exact)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            mixed = qnet(counts, history)
    assert mixed.dtype == torch.float32
    torch.testing.assert_close(mixed, exact, rtol=0.05, atol=2e-3)


class _MapMLP(torch.nn.Module):
    """A module of one's own over the observation map: it would fail on uint8 counts."""

    in_key = "observation_map"

    def __init__(self, in_shape):
        super().__init__()
        self.fc = torch.nn.Linear(int(torch.Size(in_shape).numel()), 8)
        self.out_features = 8
        self.seen: list[torch.dtype] = []

    def forward(self, x):
        self.seen.append(x.dtype)
        return self.fc(x.flatten(1))


def test_a_module_of_ones_own_gets_the_shares_of_a_counts_map():
    from vpp.transforms import shares_from_counts

    qnet = QNetwork({"mine": _MapMLP}, SHAPES, NUM_ACTIONS)
    counts = torch.randint(0, 40, (2, *SHAPES["observation_map"]), dtype=torch.uint8)
    with torch.no_grad():
        assert torch.equal(qnet(counts), qnet(shares_from_counts(counts)))
    assert set(qnet.blocks["mine"].seen) == {torch.float32}
