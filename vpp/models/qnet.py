"""The Q-network: input modules side by side, their features concatenated, then a head to the Q-values.

:class:`QNetwork` takes its input modules as built modules or as factories called with
the shape of the input they read (how Hydra's ``_partial_: true`` configs arrive), and its
``forward`` takes one tensor per entry of :attr:`QNetwork.in_keys`, so that TorchRL can
wrap it as a ``TensorDictModule``. :func:`build_qnet` builds one from plain dicts such as
``conf/network/ot.yaml``'s ``modules``: a name of :data:`NETWORK_MODULES`, or any class
given by its dotted path as ``_target_``.

>>> import torch
>>> from tensordict import TensorDict
>>> from tensordict.nn import TensorDictModule
>>> shapes = {"observation_map": (20, 18, 36), "pose_history": (5, 6)}
>>> qnet = build_qnet({"o": {}, "t": {"lstm_hidden": 96}}, shapes, num_actions=10)
>>> qnet.in_keys
['observation_map', 'pose_history']
>>> sum(p.numel() for p in qnet.parameters())  # the paper's O + T network
1182942
>>> policy = TensorDictModule(qnet, in_keys=qnet.in_keys, out_keys=["action_value"])
>>> td = TensorDict({k: torch.zeros(2, *s) for k, s in shapes.items()}, batch_size=[2])
>>> policy(td)["action_value"].shape
torch.Size([2, 10])

A module of one's own, by its dotted path (it needs an ``in_key`` and maps
``(B, *in_shape)`` to ``(B, F)``):

>>> qnet = build_qnet({"pose": {"_target_": "vpp.models.TModule", "lstm_hidden": 16}}, shapes, 10, head=[32, 32])
>>> qnet(torch.zeros(4, 7, 5, 6)).shape  # any leading dims
torch.Size([4, 7, 10])
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch
from torch import nn

from vpp.models.modules import OModule, TModule, compute_dtype, mlp
from vpp.transforms.observation_map import shares_from_counts

__all__ = ["NETWORK_MODULES", "QNetwork", "build_qnet"]

#: The input modules :func:`build_qnet` knows by name.
NETWORK_MODULES: dict[str, type[nn.Module]] = {"o": OModule, "t": TModule}

ModuleFactory = Callable[[tuple[int, ...]], nn.Module]


def _in_key(entry: Any) -> str | None:
    """The ``in_key`` of a module, a module class, or a ``functools.partial`` of one."""
    for obj in (entry, getattr(entry, "func", None)):
        key = getattr(obj, "in_key", None)
        if isinstance(key, str):
            return key
    return None


def _shape(value: Sequence[int]) -> tuple[int, ...]:
    return tuple(int(v) for v in value)


class QNetwork(nn.Module):
    """Input modules, their features concatenated, FC layers with ReLU, a linear layer to the Q-values.

    Under ``torch.autocast`` (``DQNConfig.precision="bf16"``) the input modules run in the
    autocast dtype and the head in float32, so the Q-values are float32. An observation map
    given as integer counts (``ObservationMap(dtype="uint8")``) reaches every module as its
    shares, so a module of one's own never sees the counts.

    Args:
        modules: name to a built module or a factory called with the shape of the module's
            ``in_key`` (e.g. ``functools.partial(OModule, conv_channels=(36, 48))`` or a
            module class). Each module needs an ``in_key`` and maps ``(B, *in_shape)`` to
            ``(B, F)``; ``F`` is read from ``out_features`` or found with a dry run.
        input_shapes: tensordict key to the input's shape without batch dims, e.g.
            ``{"observation_map": (20, 18, 36), "pose_history": (5, 6)}``.
        num_actions: the number of Q-values.
        head: sizes of the hidden FC layers after the concatenation.
    """

    def __init__(
        self,
        modules: Mapping[str, ModuleFactory] | Mapping[str, nn.Module],
        input_shapes: Mapping[str, Sequence[int]],
        num_actions: int,
        head: Sequence[int] = (64,),
    ) -> None:
        super().__init__()
        if not modules:
            raise ValueError("QNetwork needs at least one input module")
        shapes = {str(key): _shape(shape) for key, shape in input_shapes.items()}
        self.blocks = nn.ModuleDict()
        self.input_shapes: list[tuple[int, ...]] = []
        self._in_keys: list[str] = []
        features = 0
        for name, entry in modules.items():
            key = _in_key(entry)
            if key is None:
                raise ValueError(f"network module {name!r} ({entry!r}) has no string attribute in_key")
            if key not in shapes:
                raise ValueError(f"network module {name!r} reads {key!r}, but input_shapes has only {sorted(shapes)}")
            module = entry if isinstance(entry, nn.Module) else self._build(name, entry, shapes[key])
            self.blocks[name] = module
            self.input_shapes.append(shapes[key])
            self._in_keys.append(key)
            features += self._out_features(name, module, shapes[key])
        head = tuple(int(h) for h in head)
        self.num_actions = int(num_actions)
        self.head = nn.Sequential(*mlp(features, head), nn.Linear(head[-1] if head else features, self.num_actions))

    @staticmethod
    def _build(name: str, factory: ModuleFactory, shape: tuple[int, ...]) -> nn.Module:
        try:
            module = factory(shape)
        except (TypeError, ValueError) as error:
            raise ValueError(f"network module {name!r}: cannot build it for input shape {shape}: {error}") from error
        if not isinstance(module, nn.Module):
            raise ValueError(f"network module {name!r}: its factory returned {type(module).__name__}, not a module")
        return module

    @staticmethod
    def _out_features(name: str, module: nn.Module, shape: tuple[int, ...]) -> int:
        size = getattr(module, "out_features", None)
        if isinstance(size, int):
            return size
        parameter = next(module.parameters(), None)
        device = parameter.device if parameter is not None else None
        training = module.training
        try:
            with torch.no_grad():
                out = module.eval()(torch.zeros(1, *shape, device=device))
        finally:
            module.train(training)
        if out.ndim != 2 or out.shape[0] != 1:
            raise ValueError(f"network module {name!r} maps (1, *{shape}) to {tuple(out.shape)}, expected (1, F)")
        return int(out.shape[1])

    @property
    def in_keys(self) -> list[str]:
        """The tensordict keys :meth:`forward` takes, one per module, in order."""
        return list(self._in_keys)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        """One tensor ``(*batch, *input_shape)`` per entry of :attr:`in_keys` to ``(*batch, num_actions)``."""
        if len(inputs) != len(self._in_keys):
            raise ValueError(f"QNetwork takes {len(self._in_keys)} inputs ({self._in_keys}), got {len(inputs)}")
        batch: torch.Size | None = None
        features = []
        for key, shape, module, x in zip(self._in_keys, self.input_shapes, self.blocks.values(), inputs, strict=True):
            lead = x.shape[: x.ndim - len(shape)]
            if tuple(x.shape[len(lead) :]) != shape or (batch is not None and lead != batch):
                expected = f"(*{tuple(batch)}, *{shape})" if batch is not None else f"(*batch, *{shape})"
                raise ValueError(f"QNetwork input {key!r} has shape {tuple(x.shape)}, expected {expected}")
            batch = lead
            if key == OModule.in_key and not x.is_floating_point():
                x = shares_from_counts(x, compute_dtype(x.device.type))
            features.append(module(x.reshape(-1, *shape)))
        assert batch is not None
        # The head runs in float32 even under autocast (bf16 training): the Q-values, and
        # so the TD errors, the loss and the priorities, keep full precision.
        joined = torch.cat([f.float() for f in features], dim=-1)
        with torch.autocast(joined.device.type, enabled=False):
            q = self.head(joined)
        return q.reshape(*batch, self.num_actions)


def _plain(value: Any) -> Any:
    """Config values as plain Python: mappings to dicts, sequences (ListConfig too) to tuples."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, Sequence) and not isinstance(value, str | bytes):
        return tuple(_plain(v) for v in value)
    return value


def _resolve(name: str, target: Any) -> Callable[..., nn.Module]:
    """The class (or callable) a ``_target_`` names by its dotted path."""
    if callable(target):
        return target
    if not isinstance(target, str) or "." not in target:
        raise ValueError(
            f"network module {name!r}: _target_ must be a dotted path 'package.module.Class', got {target!r}"
        )
    parts = target.split(".")
    for split in range(len(parts) - 1, 0, -1):
        module_name = ".".join(parts[:split])
        try:
            obj: Any = importlib.import_module(module_name)
        except ModuleNotFoundError as error:
            if error.name is not None and module_name.startswith(error.name):
                continue  # that prefix is not a module: try a shorter one
            raise ValueError(f"network module {name!r}: importing {module_name!r} failed: {error}") from error
        try:
            for attr in parts[split:]:
                obj = getattr(obj, attr)
        except AttributeError as error:
            raise ValueError(f"network module {name!r}: cannot resolve _target_ {target!r}: {error}") from error
        if not callable(obj):
            raise ValueError(f"network module {name!r}: _target_ {target!r} is not callable")
        return obj
    raise ValueError(f"network module {name!r}: cannot import any module of _target_ {target!r}")


def build_qnet(
    spec: Mapping[str, Mapping[str, Any] | None],
    input_shapes: Mapping[str, Sequence[int]],
    num_actions: int,
    head: Sequence[int] = (64,),
) -> QNetwork:
    """A :class:`QNetwork` from plain dicts (or OmegaConf configs), e.g. ``conf/network/ot.yaml``.

    Args:
        spec: module name to its keyword arguments, in order. A dict with ``_target_``
            (a dotted path, resolved with importlib) builds that class; otherwise the name
            must be one of :data:`NETWORK_MODULES`. The class is called with the input
            shape of its ``in_key`` first, then the keyword arguments.
        input_shapes: as for :class:`QNetwork`.
        num_actions: as for :class:`QNetwork`.
        head: as for :class:`QNetwork`.

    Raises:
        ValueError: naming the module, for an unknown name, a bad ``_target_`` or bad arguments.
    """
    factories: dict[str, ModuleFactory] = {}
    for name, args in spec.items():
        name = str(name)
        kwargs = _plain(args) if args is not None else {}
        if not isinstance(kwargs, dict):
            raise ValueError(f"network module {name!r}: expected a mapping of arguments, got {args!r}")
        kwargs.pop("_partial_", None)
        if "_target_" in kwargs:
            cls = _resolve(name, kwargs.pop("_target_"))
        elif name in NETWORK_MODULES:
            cls = NETWORK_MODULES[name]
        else:
            known = ", ".join(sorted(NETWORK_MODULES))
            raise ValueError(f"unknown network module {name!r} (known: {known}; or give a _target_ class path)")
        factories[name] = functools.partial(cls, **kwargs)
    return QNetwork(factories, _plain(input_shapes), num_actions, head=_plain(head))
