"""The pretrained policy that ships with vpp, and the small file format it ships in.

A *policy file* holds what acting needs and nothing a training run needs: the online
Q-network's weights, the network config that builds it, the inputs and action count it
expects (with the env settings that make them), how it was trained, and the figures it
reached on the evaluation episodes. :func:`load_pretrained` turns one into a TensorDict
module that acts on :func:`vpp.make_env` outputs; ``vpp-eval policy=learned
checkpoint=pretrained`` evaluates the shipped one beside any other policy.

>>> import vpp
>>> from vpp.pretrained import env_settings
>>> tiny = {"world_size": [1.5, 1.5, 1.0], "resolution": 0.05, "num_plants": 1}
>>> env = vpp.make_env(num_envs=1, scene=tiny, **env_settings())  # the inputs it reads
>>> policy = vpp.load_pretrained(env)  # reads observation_map, pose_history (and action_mask)
>>> env.rollout(3, policy)["action"].shape
torch.Size([1, 3])

:func:`export_policy` writes a policy file from a ``vpp-train`` checkpoint (what
``python -m vpp.pretrained`` runs to replace the shipped policy). A policy asked to act in
an env of other inputs or actions fails at load, naming what differs.
"""

from __future__ import annotations

import argparse
import functools
import json
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import torch
import yaml
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase

from vpp.agents.checkpoint import actor_state, checkpoint_info, machine, save_atomic
from vpp.agents.dqn import acts_masked, epsilon_greedy, make_actor
from vpp.make import INPUT_KEYS, plain_data, qnet_for_shapes

__all__ = [
    "FORMAT",
    "PRETRAINED",
    "env_settings",
    "export_policy",
    "load_pretrained",
    "network_weights",
    "read_policy",
    "training_facts",
]

#: The policy file's format tag (bumped when its entries change meaning).
FORMAT = "vpp-policy/1"
#: The name ``vpp-eval checkpoint=`` and :func:`load_pretrained` know the shipped policy by.
PRETRAINED = "pretrained"
_SHIPPED = "pretrained_policy.pt"
#: The entries every policy file has, and what each holds.
_ENTRIES = {
    "format": "the format tag",
    "weights": "the online Q-network's weights",
    "network": "the network config group (modules, head)",
    "inputs": "the shape of each input the network reads, per environment",
    "num_actions": "the size of the action set",
    "action_mask": "whether it trained choosing among the allowed actions only",
    "env": "the env settings it trained with",
    "trained": "frames, wall time, machine and command of its training run",
    "figures": "what it reached on the evaluation episodes",
}


def shipped_path() -> Path:
    """Where the shipped policy file is installed (inside the ``vpp`` package)."""
    return Path(str(resources.files("vpp") / "data" / _SHIPPED))


def _resolve(path: str | Path | None) -> Path:
    return shipped_path() if path is None or str(path) == PRETRAINED else Path(path)


def read_policy(path: str | Path | None = None) -> dict[str, Any]:
    """A policy file's entries (default: the shipped one), checked for every entry.

    Raises:
        ValueError: naming the file, when it is missing, unreadable, not a policy file, or
            lacks an entry (naming the entry).
    """
    path = _resolve(path)
    if not path.is_file():
        raise ValueError(f"policy file {path} does not exist")
    try:
        data = _load(path)
    except Exception as error:
        raise ValueError(f"cannot read policy file {path}: {error}") from error
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise ValueError(
            f"{path} is not a {FORMAT} policy file (format: {found!r}); a vpp-train checkpoint? export it with "
            "python -m vpp.pretrained"
        )
    missing = [f"{k} ({what})" for k, what in _ENTRIES.items() if k not in data]
    if missing:
        raise ValueError(f"policy file {path} lacks {', '.join(missing)}")
    return dict(data)  # the cached entries stay as read


def _load(path: Path) -> Any:
    """``torch.load(path, weights_only=True)`` (tensors and plain data only), read once per
    version of the file: an evaluation asks for the same policy file once per epsilon and
    mask, and would otherwise read it each time."""
    stat = path.stat()
    return _load_version(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=4)
def _load_version(path: str, mtime_ns: int, size: int) -> Any:
    return torch.load(path, map_location="cpu", weights_only=True)


def is_policy_file(path: str | Path) -> bool:
    """Whether ``path`` names the shipped policy or a policy file (not a training checkpoint)."""
    if str(path) == PRETRAINED:
        return True
    try:
        data = _load(Path(path))
    except Exception:  # missing, or a training checkpoint (it holds more than weights_only allows)
        return False
    return isinstance(data, dict) and data.get("format") == FORMAT


def training_facts(source: str | Path) -> dict[str, Any]:
    """What training made a policy source: ``frames``, ``episodes``, ``wall_s`` (seconds
    of training; 0 where not recorded) and ``machine`` ("" where not recorded), and
    ``command`` where the source records it (a policy file does), with ``source`` as given.

    ``vpp-eval`` records these when it starts, so its results name the checkpoint they came
    from even after the run goes on training and overwrites ``last.pt``.

    >>> facts = training_facts("pretrained")
    >>> facts["source"], facts["frames"] > 0, facts["wall_s"] > 0
    ('pretrained', True, True)

    Raises:
        ValueError: naming the file, when it is neither a policy file nor a readable
            ``vpp-train`` checkpoint.
    """
    facts: dict[str, Any] = {"source": str(source)}
    if is_policy_file(source):
        trained = read_policy(source)["trained"]
        facts.update({k: trained[k] for k in ("frames", "episodes", "wall_s", "machine", "command") if k in trained})
        return facts
    path = Path(source)
    if not path.is_file():
        raise ValueError(f"checkpoint {path} does not exist")
    try:
        facts.update(checkpoint_info(path))
    except Exception as error:
        raise ValueError(f"cannot read checkpoint {path}: {error}") from error
    return facts


def _env_inputs(env: EnvBase) -> dict[str, tuple[int, ...]]:
    spec = env.observation_spec
    return {k: tuple(spec[k].shape[env.batch_dims :]) for k in INPUT_KEYS if k in spec.keys()}  # noqa: SIM118


#: The env settings that decide a network's input shapes and action count.
_SHAPE_SETTINGS = ("observation_map", "pose_history", "pose_absolute", "actions")


def run_spec(saved: Mapping[str, Any]) -> dict[str, Any]:
    """What a ``vpp-train`` run's network expects (``inputs``, ``num_actions``, ``env``,
    ``action_mask``: the entries :func:`check_env` reads), from its saved config.

    The shapes come from the env settings alone (:data:`_SHAPE_SETTINGS`), so a one-plant
    world builds them in a blink, whatever scene (or arm) the run trained in.
    """
    from vpp.make import make_env  # the env factory, not a layer below: only here

    saved = plain_data(saved)  # a DictConfig too
    env_settings = saved.get("env") or {}
    settings = {k: env_settings[k] for k in _SHAPE_SETTINGS if env_settings.get(k) is not None}
    tiny = make_env(num_envs=1, scene={"world_size": [1.5, 1.5, 1.0], "resolution": 0.05, "num_plants": 1}, **settings)
    return {
        "inputs": {k: list(v) for k, v in _env_inputs(tiny).items()},
        "num_actions": int(tiny.action_spec.space.n),
        "env": {k: env_settings.get(k) for k in _SHAPE_SETTINGS},
        "action_mask": bool((saved.get("agent") or {}).get("action_mask", False)),
    }


def check_env(policy: Mapping[str, Any], env: EnvBase, source: str | Path = PRETRAINED) -> None:
    """Refuse an env whose inputs or actions differ from what ``policy`` (a
    :func:`read_policy` result) expects.

    Raises:
        ValueError: naming the policy file, every input whose shape differs (with the env
            settings the policy trained with) and the action counts, when they differ.
    """
    expected = {k: tuple(v) for k, v in policy["inputs"].items()}
    found = _env_inputs(env)
    problems = []
    for key, shape in expected.items():
        if key not in found:
            problems.append(f"it reads {key!r} of shape {shape}, which this env does not write")
        elif found[key] != shape:
            problems.append(f"it reads {key!r} of shape {shape}, this env writes {found[key]}")
    actions = int(env.action_spec.space.n)
    if actions != int(policy["num_actions"]):
        problems.append(f"it chooses among {policy['num_actions']} actions, this env has {actions}")
    if problems:
        settings = {k: policy["env"].get(k) for k in _SHAPE_SETTINGS}
        raise ValueError(
            f"policy {source} does not fit this env: {'; '.join(problems)} (it trained with env settings "
            f"{json.dumps(settings)})"
        )


def env_settings(path: str | Path | None = None) -> dict[str, Any]:
    """The :func:`vpp.make_env` arguments a policy file's network needs (default: the
    shipped policy's): those of :data:`_SHAPE_SETTINGS` it trained with, so that
    ``vpp.make_env(**env_settings())`` writes the inputs it reads.

    >>> env_settings()["pose_absolute"]  # the shipped policy also reads the absolute pitch and height
    True
    """
    trained = read_policy(path)["env"]
    return {key: trained[key] for key in _SHAPE_SETTINGS if trained.get(key) is not None}


def load_pretrained(
    env: EnvBase,
    path: str | Path | None = None,
    epsilon: float = 0.0,
    action_mask: bool | None = None,
    device: torch.device | str = "cpu",
) -> TensorDictModuleBase:
    """The policy of a policy file (default: the one shipped with vpp) for ``env``.

    A TorchRL ``QValueActor`` (wrapped with ``EGreedyModule`` when ``epsilon > 0``): it
    reads ``observation_map`` and ``pose_history`` (and ``action_mask`` when masked) and
    writes ``action``, so ``env.rollout(n, policy)`` and TorchRL's collectors take it.

    Args:
        env: the env it acts in (its inputs and action count are checked).
        path: a policy file; None or ``"pretrained"`` is the shipped one.
        epsilon: the chance of a uniformly drawn action (the paper evaluated with 0.15).
        action_mask: choose only among the actions that change the pose; None: as it
            trained, where the env writes ``action_mask``.
        device: where the network runs.

    Raises:
        ValueError: naming what differs, when ``env`` has other inputs or actions;
            ``action_mask=True`` in an env without ``action_mask``.
    """
    source = _resolve(path)
    policy = read_policy(source)
    check_env(policy, env, source)
    masked = acts_masked(env, bool(policy["action_mask"]), action_mask, source)
    qnet = qnet_for_shapes(policy["network"], policy["inputs"], policy["num_actions"])
    actor = make_actor(qnet, list(qnet.in_keys), int(policy["num_actions"]), masked, device)
    actor.load_state_dict(policy["weights"])
    actor = actor.to(device)
    return actor if epsilon <= 0 else epsilon_greedy(actor, epsilon, masked)


def network_weights(source: str | Path, env: EnvBase) -> dict[str, torch.Tensor]:
    """The online Q-network's weights of a policy file (``pretrained``: the shipped one) or
    of a ``vpp-train`` checkpoint, keyed as :func:`~vpp.agents.dqn.make_actor` names them,
    after checking that the network fits ``env`` (:func:`check_env`): what
    ``vpp-train init_from=...`` starts from.

    Raises:
        ValueError: naming the file and what differs from ``env``.
    """
    if is_policy_file(source):
        policy = read_policy(source)
        check_env(policy, env, _resolve(source))
        return dict(policy["weights"])
    checkpoint = Path(source)
    if not checkpoint.is_file():
        raise ValueError(f"checkpoint {checkpoint} does not exist")
    check_env(run_spec(_run_config(checkpoint)), env, checkpoint)
    return actor_state(checkpoint)


def _run_config(checkpoint: Path) -> dict[str, Any]:
    config = checkpoint.parent.parent / ".hydra" / "config.yaml"
    if not config.is_file():
        raise ValueError(f"no training config beside the checkpoint (expected {config})")
    saved = yaml.safe_load(config.read_text())
    for key in ("network", "env", "agent"):
        if not isinstance(saved, dict) or not isinstance(saved.get(key), dict):
            raise ValueError(f"{config} has no {key!r} group (is it a vpp-train run's config?)")
    return saved


def export_policy(
    checkpoint: str | Path,
    out: str | Path,
    figures: Mapping[str, Any] | None = None,
    command: str = "",
) -> Path:
    """Write the policy file of a ``vpp-train`` checkpoint (its run's ``.hydra/`` beside it).

    ``figures`` is what the policy reached (a ``vpp-eval`` summary's ``meta`` and
    ``policies``, say); ``command`` the training command. The file is written atomically,
    as checkpoints are, and read back with ``weights_only`` (it holds tensors and plain
    data only).

    Raises:
        ValueError: naming the file, when the run saved no config or the checkpoint's
            weights do not fit the network its config builds.
    """
    checkpoint = Path(checkpoint)
    saved = _run_config(checkpoint)
    spec = run_spec(saved)
    qnet = qnet_for_shapes(saved["network"], spec["inputs"], spec["num_actions"])
    actor = make_actor(qnet, list(qnet.in_keys), spec["num_actions"])
    try:
        actor.load_state_dict(actor_state(checkpoint))
    except RuntimeError as error:
        raise ValueError(f"{checkpoint} does not fit the network of its run's config: {error}") from error
    info = checkpoint_info(checkpoint)
    data = {
        "format": FORMAT,
        "weights": {k: v.detach().cpu().contiguous() for k, v in actor.state_dict().items()},
        "network": plain_data(saved["network"]),
        **spec,
        "env": {**spec["env"], "max_steps": saved["env"].get("max_steps")}
        | {"scene": saved.get("scene"), "sensor": saved.get("sensor")},
        "trained": {
            **info,
            "machine": info["machine"] or machine(),  # a checkpoint from before it recorded one: here
            "command": command,
        },
        "figures": dict(figures or {}),
    }
    save_atomic(data, out)
    read_policy(out)
    return Path(out)


def main(argv: list[str] | None = None) -> None:
    """``python -m vpp.pretrained <checkpoint> [--summary <vpp-eval summary.json>] [--out ...]``."""
    parser = argparse.ArgumentParser(description="Write a policy file from a vpp-train checkpoint.")
    parser.add_argument("checkpoint", help="<run>/checkpoints/<file>.pt (the run's .hydra/ beside it)")
    parser.add_argument("--summary", help="a vpp-eval summary.json of this checkpoint: its rows are the figures")
    parser.add_argument("--command", default="", help="the training command, as shown with the figures")
    parser.add_argument("--out", default=str(Path("vpp") / "data" / _SHIPPED), help="the policy file to write")
    args = parser.parse_args(argv)
    figures = {}
    if args.summary:
        summary = json.loads(Path(args.summary).read_text())
        figures = {"meta": summary["meta"], "policies": summary["policies"]}
    print(export_policy(args.checkpoint, args.out, figures, args.command))


if __name__ == "__main__":
    main()
