"""run_episodes rolls out in chunks and stops once every episode is done: neither may change a record."""

import torch

import vpp
from vpp.agents.baselines import make_policy
from vpp.evaluation.runner import run_episodes

TINY = {"world_size": [1.6, 1.6, 1.0], "resolution": 0.04, "num_plants": 2, "min_spacing": 0.1, "wall_margin": 0.05}
TINY["plant_variants"] = 2


def _records(chunk: int, steps: int = 9, max_steps: int = 9) -> dict[str, torch.Tensor]:
    env = vpp.make_env(num_envs=2, scene=TINY, max_steps=max_steps, seed=3)
    torch.manual_seed(0)
    return run_episodes(env, make_policy("random", env, seed=0), steps, chunk=chunk)


def test_chunked_rollouts_record_exactly_what_one_rollout_records():
    whole, chunked = _records(chunk=100), _records(chunk=4)
    assert whole.keys() == chunked.keys()
    for key in whole:
        if key != "decision_ms":  # wall-clock time
            torch.testing.assert_close(whole[key], chunked[key], msg=key)


def test_episodes_that_all_end_early_stop_the_rollout_and_hold_their_final_values():
    # a step cap of 4 truncates every episode at step 4; 12 steps are asked for
    records = _records(chunk=2, steps=12, max_steps=4)
    assert records["roi_observable"].shape == (2, 12)
    assert records["steps_taken"].tolist() == [4, 4]
    for key in ("roi_observable", "path_length", "pose"):
        held = records[key][:, 3:]
        assert torch.equal(held, records[key][:, 3:4].expand_as(held)), key
