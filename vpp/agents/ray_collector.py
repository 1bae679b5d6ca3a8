"""Collector workers as Ray actors: TorchRL's ``RayCollector`` set up for vpp's trainer.

``TrainConfig(collector="ray", workers=N)`` (``vpp-train collector=ray
train.workers=N``) lands here. Each worker is a Ray actor running a TorchRL
``Collector`` over its own env, built from the env factory with its own seed; the
learner stays in the calling process and receives one batch of ``B`` frames at a time
from whichever worker is ready (``sync=False``). Weights are pushed to the workers by
``collector.update_policy_weights_()``, which the trainer calls every
``TrainConfig.sync_every`` updates.

Ray is an optional dependency (``pip install "vpp[ray]"``). Without ``address`` a local
Ray instance is started with one CPU per worker and no dashboard; with an address
(``"auto"`` inside a cluster job, or ``"ray://head:10001"``) the workers are scheduled on
the cluster: adding workers needs no code change, only ``train.workers``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from torchrl.collectors import Collector
from torchrl.envs import EnvBase

__all__ = ["WORKERS_JOIN_S", "make_ray_collector"]

#: Seconds the learner waits for every actor to join the weight sync. TorchRL 0.14 waits
#: 60 s (``torchrl.weight_update._ray._DIST_TIMEOUT``), less than actors importing torch
#: and building their env take on a loaded 2-core machine ("DistStoreError: wait timeout
#: after 60000ms, keys: /weight-sync/...").
WORKERS_JOIN_S = 300.0


def _allow_slow_workers(seconds: float) -> None:
    """Raise TorchRL's weight-sync wait to ``seconds`` in this (the learner's) process,
    where the store waits for the actors; never lower it."""
    from datetime import timedelta

    from torchrl.weight_update import _ray

    current = getattr(_ray, "_DIST_TIMEOUT", None)
    if isinstance(current, timedelta) and current.total_seconds() < seconds:
        _ray._DIST_TIMEOUT = timedelta(seconds=seconds)


def make_ray_collector(
    env_factory: Callable[..., EnvBase],
    policy: Callable,
    env_kwargs: Sequence[dict],
    frames_per_batch: int,
    total_frames: int,
    address: str | None = None,
):
    """A ``RayCollector`` with one actor per entry of ``env_kwargs`` (``seed=`` for each).

    Args:
        env_factory: picklable callable building the batched env (e.g. a
            ``functools.partial`` of :func:`vpp.make_env`).
        policy: the acting policy (``DQNAgent.policy``); its weights are sent to the actors.
        env_kwargs: keyword arguments of ``env_factory`` per worker.
        frames_per_batch: frames per batch of each worker (the env's batch size).
        total_frames: frames over all workers.
        address: a Ray cluster to join; ``None`` starts a local instance.

    Raises:
        ImportError: naming the extra to install when Ray is missing.
    """
    try:
        import ray  # noqa: F401
        from torchrl.collectors.distributed import RayCollector
    except ImportError as error:  # pragma: no cover - depends on the install
        raise ImportError('collector=ray needs Ray: pip install "vpp[ray]"') from error
    _allow_slow_workers(WORKERS_JOIN_S)
    workers = len(env_kwargs)
    if address is None:
        init = {"num_cpus": workers, "include_dashboard": False, "log_to_driver": False}
    else:
        init = {"address": address}
    return RayCollector(
        [env_factory] * workers,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=total_frames,
        collector_class=Collector,
        collector_kwargs=[{"create_env_kwargs": dict(kwargs)} for kwargs in env_kwargs],
        num_collectors=workers,
        sync=False,
        ray_init_config=init,
        remote_configs={"num_cpus": 1, "num_gpus": 0},
    )
