"""What the robot arm can do, measured: the seconds each action takes, and how well the
analytic reach envelope (``ArmEnv.move_allowed``: a ball around the shoulder above the
base) predicts what the inverse kinematics reaches.

Both feed the P3D env's arm-workspace variant (``env=p3d_arm``): its per-action times
and its envelope are read from here, so a change to the arm's model is re-measured with

    python benchmarks/arm_reach.py [--steps 300] [--targets 400] [--seed 0]

Part 1 walks the arm env with random actions (the arm's own scene and start poses,
position control) and records, per action, the share executed and the simulated seconds
of the executed ones. Part 2 draws camera targets uniformly inside the envelope (outside
the plant boxes), with a random yaw and a pitch on the actions' 15-degree lattice, and
asks the arm (``ArmSim.check_move``: the same IK solve, contact and path checks a move
runs) whether it reaches each from its start pose; the reachable share is printed by the
distance from the shoulder and by height above the base, with radii that keep a share of
the reachable targets. One JSON object per part.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
import torch

from vpp.envs.arm import ArmConfig, ArmEnv
from vpp.envs.reach import ArmReach


def arm_reach(config: ArmConfig) -> ArmReach:
    """The envelope about this arm's pole (its distances and heading limit: the defaults,
    as ``conf/env/p3d_arm.yaml`` sets them)."""
    return ArmReach.about(config)


def action_times(env: ArmEnv, steps: int, generator: torch.Generator) -> dict:
    """Per action: how often the arm executed it and its simulated seconds when it did;
    and how often the envelope's verdict on the action's target pose agreed with the arm."""
    names = env.actions.names
    reach = arm_reach(env.config)
    # (envelope allows, arm executed) counts over the pose-changing actions
    verdicts = {(a, e): 0 for a in (True, False) for e in (True, False)}
    seconds: dict[str, list[float]] = {n: [] for n in names}
    tried = dict.fromkeys(names, 0)
    td = env.reset()
    start = time.perf_counter()
    for _ in range(steps):
        action = torch.randint(len(names), (1,), generator=generator)
        before = float(env.clock[0])
        target = env.actions.apply(env.pose.clone(), action)
        changes = bool((target != env.pose).any())
        td = env.step(td.set("action", action))["next"]
        name = names[int(action)]
        tried[name] += 1
        if changes:
            verdicts[(bool(reach.allows(target)[0]), not bool(td["collision"][0]))] += 1
        if not bool(td["collision"][0]):
            seconds[name].append(float(env.clock[0]) - before)
        if bool(td["truncated"][0]) or bool(td["done"][0]):
            td = env.reset()
    elapsed = time.perf_counter() - start

    def stats(values: list[float]) -> dict:
        if not values:
            return {"executed": 0}
        v = np.array(values)
        return {"executed": len(v), "mean_s": round(float(v.mean()), 3), "p90_s": round(float(np.quantile(v, 0.9)), 3)}

    per_action = {n: {"tried": tried[n], **stats(seconds[n])} for n in names}
    moved = [s for n in names for s in seconds[n]]
    return {
        "part": "action_times",
        "steps": steps,
        "env_steps_per_s": round(steps / elapsed, 1),
        "executed_share": round(len(moved) / steps, 3),
        "mean_s": round(float(np.mean(moved)), 3) if moved else None,
        "per_action": per_action,
        "envelope_vs_arm": {
            "both_allow": verdicts[(True, True)],
            "envelope_allows_arm_refuses": verdicts[(True, False)],
            "envelope_refuses_arm_executes": verdicts[(False, True)],
            "both_refuse": verdicts[(False, False)],
        },
    }


def envelope_agreement(env: ArmEnv, targets: int, generator: torch.Generator, samples: str | None = None) -> dict:
    """The reachable share of targets the envelope allows, by distance from the shoulder
    and by height above the arm's base."""
    cfg, sim = env.config, env.sims[0]
    env.reset()
    start_joints = sim.joints()
    lower, upper = env.workspace
    lower, upper = lower.double(), upper.double()
    found, rows = 0, []
    pitches = [math.radians(d) for d in np.arange(-75, 76, 15) if abs(d) <= cfg.pitch_limit_deg]
    while found < targets:
        position = lower + (upper - lower) * torch.rand(64, 3, generator=generator, dtype=torch.float64)
        position = position[env.move_allowed(position)]
        for p in position:
            if found >= targets:
                break
            yaw = float(torch.rand(1, generator=generator)) * 2 * math.pi - math.pi
            pitch = pitches[int(torch.randint(len(pitches), (1,), generator=generator))]
            sim.set_joints(start_joints)
            reason = sim.check_move(np.array([*p.tolist(), yaw, pitch, 0.0]))
            distance = float((p - env.shoulder).norm())
            outward = math.atan2(float(p[1]) - cfg.pole[1], float(p[0]) - cfg.pole[0])
            relative_yaw = math.degrees(math.remainder(yaw - outward, 2 * math.pi))
            radius = math.hypot(float(p[0]) - cfg.pole[0], float(p[1]) - cfg.pole[1])
            height = float(p[2]) - cfg.pole_height
            rows.append((distance, height, math.degrees(pitch), reason == "", radius, relative_yaw))
            found += 1
    data = np.array(rows)
    reach = data[:, 3].astype(bool)
    if samples is not None:  # every target, for fitting an envelope
        header = "distance_from_shoulder,height_above_base,pitch_deg,reachable,radius_from_pole,yaw_from_outward_deg"
        np.savetxt(samples, data, delimiter=",", header=header, comments="", fmt="%.4f")

    def share(mask: np.ndarray) -> float | None:
        return round(float(reach[mask].mean()), 3) if mask.any() else None

    by_distance = {
        f"{a:.1f}-{a + 0.1:.1f}": share((data[:, 0] >= a) & (data[:, 0] < a + 0.1)) for a in np.arange(0.0, 0.8, 0.1)
    }
    by_height = {
        f"{a:.1f}-{a + 0.1:.1f}": share((data[:, 1] >= a) & (data[:, 1] < a + 0.1)) for a in np.arange(0.0, 1.2, 0.1)
    }
    by_pitch = {f"{p:+.0f}": share(np.isclose(data[:, 2], p)) for p in sorted(set(data[:, 2].round(6)))}
    # the largest ball radius inside which at least this share of the targets is reachable
    radii = {}
    for wanted in (0.8, 0.9, 0.95):
        best = None
        for r in np.arange(0.2, cfg.reach + 1e-9, 0.05):
            inside = data[:, 0] <= r
            if inside.sum() >= 20 and reach[inside].mean() >= wanted:
                best = round(float(r), 2)
        radii[f"{wanted:.2f}"] = best
    return {
        "part": "envelope",
        "targets": targets,
        "reach_m": cfg.reach,
        "reachable_share": round(float(reach.mean()), 3),
        "by_distance_from_shoulder_m": by_distance,
        "by_height_above_base_m": by_height,
        "by_pitch_deg": by_pitch,
        "radius_keeping_share": radii,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="random steps of part 1")
    parser.add_argument("--targets", type=int, default=400, help="IK targets of part 2")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--samples", help="write every target of part 2 (features, reachable) to this CSV")
    parser.add_argument("--resolution", type=float, default=0.01, help="the scene's cell size (m)")
    args = parser.parse_args()
    generator = torch.Generator().manual_seed(args.seed)
    env = ArmEnv(num_envs=1, config=ArmConfig(resolution=args.resolution), seed=args.seed)
    try:
        if args.steps > 0:
            print(json.dumps(action_times(env, args.steps, generator)))
        if args.targets > 0:
            print(json.dumps(envelope_agreement(env, args.targets, generator, args.samples)))
    finally:
        env.close()


if __name__ == "__main__":
    main()
