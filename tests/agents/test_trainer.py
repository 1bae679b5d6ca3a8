"""The training loop: update cadence, kept checkpoints, and the process-based collectors."""

from __future__ import annotations

import functools

import pytest
import torch

import vpp
from vpp.agents import DQNAgent, DQNConfig
from vpp.agents.checkpoint import checkpoint_info, machine
from vpp.agents.trainer import TrainConfig, train
from vpp.models import build_qnet

SCENE = {"world_size": [1.2, 1.2, 0.8], "resolution": 0.04, "num_plants": 1, "wall_margin": 0.1, "plant_variants": 2}
MAP = {"azimuth_bins": 8, "polar_bins": 4, "segments": 2, "max_distance": 1.0}


def _factory(**overrides):
    kwargs = {"num_envs": 2, "scene": SCENE, "scene_pool": 2, "max_steps": 10, "observation_map": MAP, **overrides}
    return functools.partial(vpp.make_env, **kwargs)


def _agent(env, device: str = "cpu", **overrides) -> DQNAgent:
    shapes = {k: tuple(env.observation_spec[k].shape[1:]) for k in ("observation_map", "pose_history")}
    net = build_qnet(
        {"o": {"conv_channels": [4], "fc": [16]}, "t": {"fc": [8], "lstm_hidden": 8, "out": 8}}, shapes, 10
    )
    config = DQNConfig(**{"batch_size": 8, "replay_start": 8, "capacity": 500, "action_mask": True, **overrides})
    return DQNAgent(net, net.in_keys, env.action_spec, config, device=device)


def _run(tmp_path, agent_overrides=None, env_overrides=None, device="cpu", **train_fields):
    factory = _factory(device=device, **(env_overrides or {}))
    env = factory(seed=0)
    agent = _agent(env, device, **(agent_overrides or {}))
    fields = {"total_frames": 40, "checkpoint_every": 1000, "log_every": 1000, "progress": False, **train_fields}
    summary = train(
        env, agent, ["observation_map", "pose_history"], TrainConfig(**fields), tmp_path, env_factory=factory
    )
    env.close()
    return agent, summary


def test_a_fractional_update_rate_carries_over_batches(tmp_path):
    # 2 frames a batch, one update every 8 frames from the batch that fills replay_start
    # (frames 7-8) on: 34 frames earn 4 updates, where rounding per batch would give 17 or 0
    agent, summary = _run(tmp_path, {"updates_per_frame": 1 / 8})
    assert summary["frames"] == 40
    assert agent.updates == 4
    assert set(summary["timing"]) == {"collect_s", "store_s", "learn_s", "other_s"}


def test_a_resumed_run_plays_new_episodes_in_the_same_scene_pool(tmp_path):
    # seed 0 with a pool of 2: the run's scenes are seeds 0 and 1, before and after a resume
    factory = _factory(max_steps=4)
    fields = {"checkpoint_every": 1000, "log_every": 1000, "progress": False}
    seen, starts = set(), []
    for total in (24, 48):
        env = factory(seed=0)
        agent = _agent(env)

        def record(_frames, base=env.base_env):
            seen.update(base.episode_scene(b).seed for b in range(2))
            starts.append(base.pose[:, :3].clone())

        train(
            env,
            agent,
            ["observation_map", "pose_history"],
            TrainConfig(total_frames=total, **fields),
            tmp_path,
            resume=True,
            on_batch=record,
        )
        env.close()
    assert seen == {0, 1}
    # the resumed part did not replay the first part's episodes from their start
    assert not torch.equal(starts[0], starts[12])


def test_keep_every_keeps_a_checkpoint_at_each_multiple(tmp_path):
    _run(tmp_path, keep_every=16)
    kept = sorted(p.name for p in (tmp_path / "checkpoints").glob("frames_*.pt"))
    assert kept == ["frames_16.pt", "frames_32.pt"]
    assert checkpoint_info(tmp_path / "checkpoints" / "frames_16.pt")["frames"] == 16
    assert checkpoint_info(tmp_path / "checkpoints" / "last.pt")["frames"] == 40
    assert checkpoint_info(tmp_path / "checkpoints" / "last.pt")["machine"] == machine()  # e.g. "x86_64, 2 CPUs"
    assert machine().endswith(" CPUs")


def test_bf16_and_uint8_maps_train_and_store_a_quarter_of_the_bytes(tmp_path):
    agent, _ = _run(tmp_path, {"precision": "bf16"}, {"observation_map": {**MAP, "dtype": "uint8"}})
    stored = agent.buffer.storage._storage
    assert stored["observation_map"].dtype == torch.uint8
    assert stored["next", "observation_map"].dtype == torch.uint8
    assert agent.updates > 0 and agent.last_batch["td_error"].dtype == torch.float32


def test_the_async_collector_steps_the_env_in_a_worker_and_the_learner_learns(tmp_path):
    agent, summary = _run(tmp_path, collector="async", threads=1, total_frames=60)
    assert summary["frames"] == 60
    assert agent.updates == 60 - 6  # one per frame from the batch that fills replay_start (8) on
    assert len(agent.buffer) == 60
    # the worker acted with the learner's weights: every action it took was allowed
    sample = agent.buffer.storage[:60]
    assert sample["action_mask"].gather(-1, sample["action"].unsqueeze(-1)).all()


def test_the_async_collector_needs_an_env_factory(tmp_path):
    env = _factory()(seed=0)
    agent = _agent(env)
    with pytest.raises(ValueError, match="env_factory"):
        train(env, agent, ["observation_map", "pose_history"], TrainConfig(total_frames=4, collector="async"), tmp_path)
    env.close()


def test_bad_collector_settings_are_refused_naming_the_key():
    with pytest.raises(ValueError, match="collector"):
        TrainConfig(collector="threads")
    with pytest.raises(ValueError, match="workers"):
        TrainConfig(workers=0)
    with pytest.raises(ValueError, match="keep_every"):
        TrainConfig(keep_every=0)


@pytest.mark.slow
def test_the_ray_collector_runs_two_local_workers(tmp_path):
    pytest.importorskip("ray", reason='collector=ray needs the extra: pip install "vpp[ray]"')
    import ray

    try:
        agent, summary = _run(tmp_path, collector="ray", workers=2, total_frames=40, sync_every=4)
    finally:
        ray.shutdown()
    assert summary["frames"] == 40
    assert agent.updates == 40 - 6 and len(agent.buffer) == 40
    # the learner waited long enough for slow actors to join the weight sync (a loaded CI machine)
    from torchrl.weight_update import _ray

    from vpp.agents.ray_collector import WORKERS_JOIN_S

    assert _ray._DIST_TIMEOUT.total_seconds() >= WORKERS_JOIN_S


def test_an_async_worker_acts_with_the_learners_current_epsilon_and_weights():
    # What the trainer relies on: the policy's parameters and buffers (epsilon) are in
    # shared memory, so a change in the learner reaches the worker within a batch or two.
    from torchrl.collectors import AsyncCollector

    factory = _factory(num_envs=8)
    env = factory(seed=0)
    agent = _agent(env, eps_start=1.0, eps_end=0.0, eps_frames=10)
    env.close()
    collector = AsyncCollector(factory, agent.policy, frames_per_batch=8, total_frames=8 * 12, create_env_kwargs={})
    greedy = []
    try:
        for i, data in enumerate(collector):
            if i == 3:
                agent.anneal(100)  # epsilon 1 -> 0 in the learner
            greedy.append(float((data["action"] == data["action_value"].argmax(-1)).float().mean()))
    finally:
        collector.shutdown()
    assert min(greedy[:3]) < 1.0  # random actions while epsilon was 1
    assert greedy[-4:] == [1.0] * 4  # greedy once the learner's epsilon is 0


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU (benchmarks/gpu_check.sh runs it)")
@pytest.mark.parametrize("collector", ["sync", "async"])
def test_training_on_cuda_with_bf16_and_uint8_maps(tmp_path, collector):
    overrides = {"observation_map": {**MAP, "dtype": "uint8"}}
    agent, summary = _run(
        tmp_path, {"precision": "bf16"}, overrides, device="cuda", collector=collector, total_frames=40
    )
    assert summary["frames"] == 40 and agent.updates == 40 - 6
    assert agent.buffer.storage._storage["observation_map"].device.type == "cuda"


def _validated(tmp_path, scores, total_frames=40, resume=False):
    """A run validated every 8 frames, each validation returning the next of ``scores``."""
    factory = _factory()
    env = factory(seed=0)
    agent = _agent(env)
    fields = {"checkpoint_every": 1000, "log_every": 1000, "progress": False, "validate_every": 8}
    config = TrainConfig(total_frames=total_frames, **fields)
    seen = iter(scores)
    summary = train(
        env, agent, ["observation_map", "pose_history"], config, tmp_path, resume=resume, validate=lambda: next(seen)
    )
    env.close()
    return summary


def test_the_best_validated_policy_is_kept_beside_the_last(tmp_path):
    # validations at 8, 16, 24, 32, 40 frames; the best score comes at 24
    summary = _validated(tmp_path, [0.2, 0.5, 0.9, 0.4, 0.6])
    assert summary["best"] == {"frames": 24, "score": 0.9}
    assert checkpoint_info(tmp_path / "checkpoints" / "best.pt")["frames"] == 24
    assert summary["timing"]["validate_s"] >= 0
    # a resumed run goes on from the record: 0.8 at 48 frames does not beat 0.9
    resumed = _validated(tmp_path, [0.8], total_frames=48, resume=True)
    assert resumed["best"] == {"frames": 24, "score": 0.9}
    fresh = _validated(tmp_path, [0.1, 0.3, 0.2, 0.1, 0.1])  # a fresh run in the same folder starts over
    assert fresh["best"] == {"frames": 16, "score": 0.3}
    assert checkpoint_info(tmp_path / "checkpoints" / "best.pt")["frames"] == 16


def test_validating_without_a_validation_is_refused(tmp_path):
    env = _factory()(seed=0)
    config = TrainConfig(total_frames=8, progress=False, validate_every=4)
    with pytest.raises(ValueError, match="validate_every"):
        train(env, _agent(env), ["observation_map", "pose_history"], config, tmp_path)
    env.close()
