"""The paper's "P3D environment": a free-flying camera exploring a voxel world of plants.

:class:`P3DEnv` is a batched TorchRL ``EnvBase`` (``batch_size=[B]``, any device). Each
environment holds its own scene, camera pose and belief map; a step moves every camera by
its action, takes a depth frame into the belief and reports what changed. The network's
inputs and the reward are not made here but by transforms on top
(:mod:`vpp.transforms`, assembled by :func:`vpp.make_env`; see the architecture page).

Its outputs are those of every view-planning env (the table in
:class:`~vpp.envs.base.ViewPlanningEnvBase`; the key names are :data:`vpp.envs.KEYS`):
``pose``, ``pose_delta``, the new-cell counts, ``collision`` (a move into a wall or a plant
box is refused), ``action_mask``, ``coverage`` and the ``belief`` by reference.

A reset (all environments, or those flagged in ``"_reset"``) draws a scene from the
:class:`~vpp.envs.scenes.SceneSampler`, puts the camera at a random position outside
every plant box looking level in a random yaw, and takes the first frame, so the first
observation already shows what the camera sees.

With ``reach`` (an :class:`~vpp.envs.reach.ArmReach`) the camera keeps to the poses an arm
on a pole holds: a move or turn out of that envelope is refused like a move into a wall,
and episodes start inside it. With ``clock`` (a :class:`~vpp.envs.reach.MoveClock`) each
executed action costs simulated seconds, written as ``sim_time``, and an episode is
truncated at the clock's budget, as in the arm env (``env=p3d_arm`` sets both).

>>> from vpp.scene import SceneConfig
>>> env = P3DEnv(num_envs=2, scene=SceneConfig(world_size=(1.5, 1.5, 1.0), resolution=0.05, num_plants=1), seed=0)
>>> td = env.rollout(3)
>>> td.batch_size, td["next", "pose"].shape
(torch.Size([2, 3]), torch.Size([2, 3, 6]))
"""

from __future__ import annotations

import math

import torch
from torchrl.data import TensorSpec, Unbounded

from vpp.envs.actions import ActionSet
from vpp.envs.base import TargetCells, ViewPlanningEnvBase
from vpp.envs.keys import COVERAGE_KEYS, KEYS
from vpp.envs.reach import ArmReach, MoveClock
from vpp.envs.scenes import EpisodeScene, SceneSampler
from vpp.scene.layout import Scene, SceneConfig
from vpp.sensor.camera import PinholeCamera
from vpp.sensor.depth_camera import DepthCamera
from vpp.sensor.kernels import pack_labels
from vpp.sensor.observability import ObservabilityConfig
from vpp.world.belief import BeliefMap, Mode
from vpp.world.grid import GridGeometry

__all__ = ["COVERAGE_KEYS", "P3DEnv"]


class P3DEnv(ViewPlanningEnvBase):
    """Batched next-best-view environment over procedural (or loaded) plant scenes.

    Args:
        num_envs: batch size ``B``.
        scene: how scenes are built (default: the paper's 4 m x 4 m x 1.5 m world at 1 cm
            with four plants).
        camera: the depth camera (default: the paper's 80 x 60 pinhole, 3 m).
        belief_mode: ``"ideal"`` (cells take their true label when seen, the paper's
            simulation) or ``"probabilistic"`` (OctoMap log-odds).
        actions: the action set (default: the paper's ten, 0.2 m and 15 deg).
        fixed_scene: play every episode in the one scene of ``scene_seed``.
        scene_seed: the fixed scene's seed, and the scene pool's first seed (default:
            ``seed``).
        scene_pool: draw scenes from this many seeds instead of fresh ones each episode.
        observability: how the observable cells are found.
        workspace_margin: the camera keeps this far (m) from the world's walls, floor and
            ceiling; a move that would come closer is refused.
        reach: keep the camera in a robot arm's envelope (refused otherwise); ``None``:
            anywhere in the workspace.
        clock: simulated seconds per executed action, and the episode's time budget
            (``sim_time``, truncation); ``None``: no clock.
        device: where the beliefs, poses and outputs live.
        seed: seeds scenes, start poses and depth noise. :meth:`set_seed` later reseeds
            only the draws (which scene of the pool, fresh scenes, start poses, noise):
            the fixed scene and the pool stay those of construction, so a resumed run
            trains on the same scenes.
    """

    def __init__(
        self,
        num_envs: int = 1,
        scene: SceneConfig | None = None,
        camera: DepthCamera | None = None,
        belief_mode: Mode = "ideal",
        actions: ActionSet | None = None,
        fixed_scene: bool = False,
        scene_seed: int | None = None,
        scene_pool: int | None = None,
        observability: ObservabilityConfig | None = None,
        workspace_margin: float = 0.05,
        device: torch.device | str = "cpu",
        seed: int | None = 0,
        reach: ArmReach | None = None,
        clock: MoveClock | None = None,
    ) -> None:
        scene_config = scene or SceneConfig()
        # The grid make_scene builds for this config.
        geometry = GridGeometry.from_bounds((0.0, 0.0, 0.0), scene_config.world_size, scene_config.resolution)
        super().__init__(num_envs, actions or ActionSet.standard(), geometry, belief_mode, True, device)
        self.scene_config = scene_config
        self.camera = camera or DepthCamera(PinholeCamera())
        self.fixed_scene = bool(fixed_scene)
        self.scene_seed = scene_seed
        self.workspace_margin = float(workspace_margin)
        # The mask's workspace is the one this env lets the camera move in.
        observability = observability or ObservabilityConfig(
            margin=self.workspace_margin, max_range=self.camera.camera.max_range
        )
        # Which scenes: fixed at construction, never moved by set_seed.
        first_scene = int(scene_seed) if scene_seed is not None else (0 if seed is None else int(seed))
        self.sampler = SceneSampler(
            self.scene_config,
            fixed_seed=first_scene if self.fixed_scene else None,
            pool=scene_pool,
            pool_base=first_scene,
            observability=observability,
        )
        lower = torch.tensor(self.geometry.origin, dtype=torch.float64) + self.workspace_margin
        upper = torch.tensor(self.geometry.upper, dtype=torch.float64) - self.workspace_margin
        if not bool((lower < upper).all()):
            raise ValueError(f"workspace_margin {workspace_margin} m leaves no room in a world of {self.geometry.size}")
        self.reach, self.clock = reach, clock
        if reach is not None:  # the workspace box is the envelope's, within the world's
            envelope = reach.bounds()
            lower, upper = torch.maximum(lower, envelope[0]), torch.minimum(upper, envelope[1])
            if not bool((lower < upper).all()):
                raise ValueError(f"the arm's envelope {reach} lies outside the world of {self.geometry.size}")
        self._lower, self._upper = lower.to(self.device), upper.to(self.device)
        self.elapsed = torch.zeros(num_envs, 1, dtype=torch.float64, device=self.device)
        self.step_seconds = torch.zeros(num_envs, 1, dtype=torch.float64, device=self.device)

        B = num_envs
        self.belief = BeliefMap(self.geometry, B, mode=belief_mode, device=self.device)
        # The probabilistic belief does not hold the truth: keep it packed, once per scene.
        self._truth = (
            pack_labels(torch.zeros(B, *self.geometry.shape, dtype=torch.uint8)).to(self.device)
            if (belief_mode == "probabilistic")
            else None
        )
        self._boxes = torch.zeros(B, 0, 2, 3, dtype=torch.float64, device=self.device)
        self._episodes: list[EpisodeScene | None] = [None] * B
        self._finish_init(seed)

    @property
    def pinhole(self) -> PinholeCamera:
        """The camera's optics."""
        return self.camera.camera

    # ------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        seed = 0 if seed is None else int(seed)
        self._generator = torch.Generator().manual_seed(seed)
        self._noise = torch.Generator(device=self.device).manual_seed(seed + 1)

    # ------------------------------------------------------------------ episodes
    def _start_episodes(self, rows: torch.Tensor) -> None:
        for r in rows.tolist():
            episode = self.sampler.draw(self._generator)
            # One grid at a time into the belief (or the packed truth), then let it go.
            truth = episode.scene.ground_truth.labels.to(self.device)
            if self.belief_mode == "ideal":
                self.belief.reset(truth, env_mask=self._mask(torch.tensor([r])))
            else:
                self.belief.reset(env_mask=self._mask(torch.tensor([r])))
                self._truth[r] = pack_labels(truth.unsqueeze(0))[0]
            del truth
            episode.release()
            self._episodes[r] = episode
        self._boxes = self._stack_boxes()
        self._set_targets(
            [TargetCells(e.roi, e.occupied, e.roi_is_observable, e.occupied_is_observable) for e in self._episodes]  # type: ignore[union-attr]
        )
        self.pose[rows] = self._start_poses(rows)
        self.elapsed[rows] = 0.0
        self.step_seconds[rows] = 0.0
        self._frame(rows)

    def _mask(self, rows: torch.Tensor) -> torch.Tensor:
        mask = torch.zeros(self.batch_size[0], dtype=torch.bool, device=self.device)
        mask[rows] = True
        return mask

    def _stack_boxes(self) -> torch.Tensor:
        boxes = [e.collision_boxes if e is not None else torch.zeros(0, 2, 3) for e in self._episodes]
        width = max(b.shape[0] for b in boxes)
        # Padding boxes are empty (min above max), so nothing is ever inside them.
        out = torch.full((len(boxes), width, 2, 3), 0.0, dtype=torch.float64)
        out[:, :, 0], out[:, :, 1] = math.inf, -math.inf
        for i, b in enumerate(boxes):
            out[i, : b.shape[0]] = b
        return out.to(self.device)

    def _start_poses(self, rows: torch.Tensor) -> torch.Tensor:
        """Uniform positions in the workspace outside every plant box (and in the arm's
        envelope, with ``reach``); level, random yaw (within the envelope's heading limit
        of outward, with ``reach``)."""
        lower, upper = self._lower.cpu(), self._upper.cpu()
        boxes = self._boxes[rows].cpu()
        out = torch.zeros(rows.numel(), 6, dtype=torch.float64)
        for i in range(rows.numel()):
            for _attempt in range(10_000):
                p = lower + torch.rand(3, generator=self._generator, dtype=torch.float64) * (upper - lower)
                free = not ((p >= boxes[i, :, 0]) & (p <= boxes[i, :, 1])).all(-1).any()
                if free and (self.reach is None or bool(self.reach.holds(p[None])[0])):
                    break
            else:
                raise ValueError("no free start position found: the plant boxes fill the workspace")
            out[i, :3] = p
            turn = (torch.rand((), generator=self._generator, dtype=torch.float64) * 2 - 1) * math.pi
            if self.reach is None:
                out[i, 3] = turn
            else:  # a heading the arm holds: within its limit of outward
                outward = math.atan2(float(p[1]) - self.reach.pole[1], float(p[0]) - self.reach.pole[0])
                limit = math.radians(self.reach.max_yaw_deg)
                out[i, 3] = math.remainder(outward + float(turn) / math.pi * limit, 2 * math.pi)
        return out.to(self.device)

    # ------------------------------------------------------------------ moving and sensing
    def _move(self, action: torch.Tensor) -> torch.Tensor:
        candidate = self.actions.apply(self.pose, action)
        is_move = self.actions.is_move(action)
        blocked = is_move & ~self.move_allowed(candidate[:, :3])
        changes = (candidate != self.pose).any(-1)
        if self.reach is not None:  # a turn (or a move) the arm cannot hold: refused too
            blocked |= changes & ~self.reach.faces_outward(candidate)
        if self.clock is not None:  # an executed action costs its seconds; a refused one none
            seconds = self.clock.seconds(is_move).to(self.device)
            self.step_seconds = torch.where(changes & ~blocked, seconds, torch.zeros_like(seconds)).unsqueeze(-1)
            self.elapsed += self.step_seconds
        self.pose = torch.where(blocked.unsqueeze(-1), self.pose, candidate)
        return blocked

    def move_allowed(self, position: torch.Tensor, env_index: torch.Tensor | None = None) -> torch.Tensor:
        """Whether camera positions ``(K, 3)`` lie in the workspace (and the arm's
        envelope, with ``reach``) and outside every plant box of their environment
        (``env_index`` ``(K,)``, default: one row per env). The envelope's heading limit
        is a property of a pose, not a position: :meth:`executable_actions` and the
        step apply it."""
        boxes = self._boxes if env_index is None else self._boxes[env_index]
        inside = ((position >= self._lower) & (position <= self._upper)).all(-1)
        in_box = ((position[:, None] >= boxes[:, :, 0]) & (position[:, None] <= boxes[:, :, 1])).all(-1)
        allowed = inside & ~in_box.any(-1)
        return allowed & self.reach.holds(position) if self.reach is not None else allowed

    def executable_actions(self) -> torch.Tensor:
        """``(B, A)`` bool: which actions would change the camera pose from here.

        ``False`` for a move the env would refuse (out of the workspace, into a plant
        box) and for a pitch turn already at the pitch limit; both leave the camera
        where it is, which is how a greedy policy gets stuck. A yaw turn always
        changes the pose, so every row allows something.
        """
        # the envelope's heading limit holds for turns and moves alike
        heading_ok = None if self.reach is None else self.reach.faces_outward
        return self.actions.changes_pose(self.pose, self.move_allowed, heading_ok)

    # ------------------------------------------------------------------ the clock
    def _extra_specs(self) -> dict[str, TensorSpec]:
        if self.clock is None:
            return {}
        clock = Unbounded(shape=(*self.batch_size, 1), dtype=torch.float32, device=self.device)
        return {KEYS.sim_time: clock, KEYS.move_time: clock.clone()}

    def _extra_outputs(self) -> dict[str, torch.Tensor]:
        if self.clock is None:
            return {}
        return {KEYS.sim_time: self.elapsed.float(), KEYS.move_time: self.step_seconds.float()}

    def _truncated(self) -> torch.Tensor:
        if self.clock is None:
            return super()._truncated()
        return self.elapsed >= self.clock.budget

    def _sense(self, belief: BeliefMap, rows: torch.Tensor) -> torch.Tensor:
        """One depth frame per env of ``rows`` into ``belief``; the new-cell counts."""
        pose = self.pose[rows]
        if self.belief_mode == "ideal":
            scan = self.camera.scan(belief, pose[:, :3], pose[:, 3:6], generator=self._noise)
        else:
            scan = self.camera.scan(
                belief, pose[:, :3], pose[:, 3:6], ground_truth=self._truth, world_index=rows, generator=self._noise
            )
        return scan.new_counts

    # ------------------------------------------------------------------ access
    def episode_scene(self, index: int) -> EpisodeScene:
        """The scene environment ``index`` is playing in (after a reset), with its seed
        and coverage targets."""
        episode = self._episodes[index]
        if episode is None:
            raise ValueError(f"environment {index} has not been reset yet")
        return episode

    def scene_of(self, index: int) -> Scene:
        """The scene environment ``index`` is playing in (after a reset)."""
        return self.episode_scene(index).scene
