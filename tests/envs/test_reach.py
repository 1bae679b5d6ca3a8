"""The arm's envelope and clock in the P3D env (vpp.envs.reach, env=p3d_arm): what it
refuses, what the mask says, where episodes start, and the simulated seconds."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

import vpp
from vpp.envs import ActionSet, P3DEnv
from vpp.envs.reach import ArmReach, MoveClock
from vpp.scene import SceneConfig

#: The arm's layout at 4 cm: four plants around the pole at (1.2, 1.2).
SCENE = SceneConfig(
    world_size=(2.4, 2.4, 1.4),
    resolution=0.04,
    num_plants=4,
    placement="fixed",
    positions=((1.8, 1.8), (0.6, 0.6), (1.8, 0.6), (0.6, 1.8)),
    wall_margin=0.0,
    plant_variants=2,
)
REACH = ArmReach(pole=(1.2, 1.2), base_height=0.4)
ACTIONS = ActionSet.standard(move_step=0.1, turn_step_deg=15.0, pitch_limit_deg=80.0)


def _env(num_envs: int = 1, clock: MoveClock | None = None, seed: int = 0) -> P3DEnv:
    return P3DEnv(num_envs=num_envs, scene=SCENE, actions=ACTIONS, reach=REACH, clock=clock, seed=seed)


def _step(env: P3DEnv, action: int) -> TensorDict:
    return env.step(TensorDict({"action": torch.full((env.batch_size[0],), action)}, batch_size=env.batch_size))["next"]


@settings(max_examples=60, deadline=None)
@given(
    distance=st.floats(0.0, 1.2),
    height=st.floats(-0.3, 1.3),
    azimuth=st.floats(-math.pi, math.pi),
    turned=st.floats(-math.pi, math.pi),
)
def test_the_envelope_is_the_shell_around_the_shoulder_above_the_base_facing_outward(distance, height, azimuth, turned):
    # a camera `distance` from the shoulder towards `azimuth`, `height` above the base, its yaw `turned` from outward
    x, y, z = REACH.shoulder
    horizontal = math.sqrt(max(distance**2 - (REACH.base_height + height - z) ** 2, 0.0))
    position = [x + horizontal * math.cos(azimuth), y + horizontal * math.sin(azimuth), REACH.base_height + height]
    pose = torch.tensor([[*position, azimuth + turned, 0.0, 0.0]], dtype=torch.float64)
    true_distance = math.dist(position, REACH.shoulder)
    in_shell = REACH.min_distance <= true_distance <= REACH.max_distance and height >= REACH.clearance
    assert bool(REACH.holds(pose[:, :3])[0]) == in_shell
    if horizontal > 1e-6 and abs(abs(turned) - math.radians(REACH.max_yaw_deg)) > 1e-6:
        assert bool(REACH.faces_outward(pose)[0]) == (abs(turned) < math.radians(REACH.max_yaw_deg))
    lower, upper = REACH.bounds()
    if in_shell:  # the workspace box holds the whole envelope
        assert ((pose[0, :3] >= lower) & (pose[0, :3] <= upper)).all()


def test_bad_envelopes_and_clocks_name_the_value():
    with pytest.raises(ValueError, match="min_distance < max_distance"):
        ArmReach(pole=(1.0, 1.0), base_height=0.4, min_distance=0.9, max_distance=0.5)
    with pytest.raises(ValueError, match="max_yaw_deg"):
        ArmReach(pole=(1.0, 1.0), base_height=0.4, max_yaw_deg=0.0)
    with pytest.raises(ValueError, match="budget"):
        MoveClock(budget=0.0)
    with pytest.raises(ValueError, match="lies outside the world"):
        P3DEnv(scene=SCENE, reach=ArmReach(pole=(9.0, 9.0), base_height=0.4))
    with pytest.raises(ValueError, match=r"make_env: bad reach config \{'pole': \[1.2, 1.2\], 'height': 0.4\}"):
        vpp.make_env(scene=SCENE, reach={"pole": [1.2, 1.2], "height": 0.4})
    with pytest.raises(ValueError, match=r"make_env: bad clock config \{'seconds': 1.0\}"):
        vpp.make_env(scene=SCENE, clock={"seconds": 1.0})


def test_the_env_with_an_arm_passes_check_env_specs():
    check_env_specs(_env(num_envs=2, clock=MoveClock()))


def test_episodes_start_in_the_envelope_and_a_random_walk_never_leaves_it():
    env = _env(num_envs=6, seed=3)
    td = env.rollout(40, break_when_any_done=False)
    poses = torch.cat((td["pose"], td["next", "pose"]), 1).reshape(-1, 6).double()
    assert bool(REACH.allows(poses).all())
    refused = td["next", "collision"]
    assert refused.any(), "the envelope refused nothing in 240 random steps"


def test_a_turn_the_arm_cannot_hold_is_refused_and_masked():
    env = _env()
    env.reset()
    yaw_left, yaw_right = ACTIONS.names.index("yaw_left"), ACTIONS.names.index("yaw_right")
    # 0.6 m out along +x, level with the shoulder, turned the whole 90 degrees to the left of outward
    at_limit = torch.tensor([[1.8, 1.2, REACH.shoulder[2], math.pi / 2, 0.0, 0.0]], dtype=torch.float64)
    env.pose[:] = at_limit
    mask = env.executable_actions()[0]
    assert not mask[yaw_left] and mask[yaw_right]
    out = _step(env, yaw_left)
    assert bool(out["collision"]) and torch.equal(env.pose, at_limit)
    out = _step(env, yaw_right)
    assert not bool(out["collision"]) and env.pose[0, 3] == pytest.approx(math.pi / 2 - math.radians(15))


@settings(max_examples=25, deadline=None)
@given(
    distance=st.floats(0.3, 0.9),
    azimuth=st.floats(-math.pi, math.pi),
    height=st.floats(0.0, 1.2),
    turned=st.sampled_from([-math.pi / 2, -0.5, 0.0, 0.5, math.pi / 2]),
    pitch=st.sampled_from([-math.radians(80), 0.0, math.radians(80)]),
)
def test_the_mask_says_exactly_which_actions_the_envelope_lets_change_the_pose(
    distance, azimuth, height, turned, pitch
):
    env = _MASK_ENV
    x, y, _ = REACH.shoulder
    position = [x + distance * math.cos(azimuth), y + distance * math.sin(azimuth), REACH.base_height + height]
    pose = torch.tensor([[*position, azimuth + turned, pitch, 0.0]], dtype=torch.float64)
    env.pose[:] = pose
    mask = env.executable_actions()[0]
    for action in range(len(ACTIONS)):
        env.pose[:] = pose
        _step(env, action)
        assert bool(mask[action]) == (not torch.equal(env.pose, pose)), (ACTIONS.names[action], pose.tolist())


_MASK_ENV = _env()
_MASK_ENV.reset()


def test_the_clock_counts_each_executed_action_and_ends_the_episode_at_its_budget():
    clock = MoveClock(move_s=0.25, turn_s=0.125, budget=1.0)
    env = _env(clock=clock)
    td = env.reset()
    assert float(td["sim_time"]) == 0.0
    env.pose[:] = torch.tensor([[1.8, 1.2, REACH.shoulder[2], 0.0, 0.0, 0.0]], dtype=torch.float64)
    out = _step(env, ACTIONS.names.index("yaw_right"))
    assert float(out["sim_time"]) == pytest.approx(0.125) and float(out["move_time"]) == pytest.approx(0.125)
    out = _step(env, ACTIONS.names.index("up"))
    assert float(out["sim_time"]) == pytest.approx(0.375) and float(out["move_time"]) == pytest.approx(0.25)
    # a refused action costs nothing: turning back towards the pole past the limit
    env.pose[:] = torch.tensor([[1.8, 1.2, REACH.shoulder[2], math.pi / 2, 0.0, 0.0]], dtype=torch.float64)
    out = _step(env, ACTIONS.names.index("yaw_left"))
    assert bool(out["collision"]) and float(out["sim_time"]) == pytest.approx(0.375)
    assert float(out["move_time"]) == 0.0
    assert not bool(out["truncated"])
    for _ in range(4):  # 0.375 + 0.625 s of turns: the budget is spent
        out = _step(env, ACTIONS.names.index("yaw_right"))
    assert float(out["sim_time"]) == pytest.approx(0.875) and not bool(out["truncated"])
    out = _step(env, ACTIONS.names.index("yaw_right"))
    assert float(out["sim_time"]) == pytest.approx(1.0) and bool(out["truncated"]) and not bool(out["terminated"])
    assert float(env.reset()["sim_time"]) == 0.0


def test_without_a_clock_there_is_no_sim_time():
    assert "sim_time" not in _env().observation_spec


def test_the_time_reward_term_charges_the_seconds_of_motion():
    clock = MoveClock(move_s=0.25, turn_s=0.125)
    env = vpp.make_env(scene=SCENE, reach=REACH, clock=clock, reward={"terms": {"time": -4.0}}, max_steps=10)
    for action in ("yaw_right", "up"):
        out = env.step(env.reset().set("action", torch.tensor([ACTIONS.names.index(action)])))["next"]
        seconds = 0.0 if bool(out["collision"]) else (0.125 if action == "yaw_right" else 0.25)
        assert float(out["move_time"]) == pytest.approx(seconds)
        assert float(out["reward"]) == pytest.approx(-4.0 * seconds) == float(out["reward_terms", "time"])
