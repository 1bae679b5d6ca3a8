"""The paper's "P3D environment": a free-flying camera exploring a voxel world of plants.

:class:`P3DEnv` is a batched TorchRL ``EnvBase`` (``batch_size=[B]``, any device). Each
environment holds its own scene, camera pose and belief map; a step moves every camera by
its action, takes a depth frame into the belief and reports what changed. The network's
inputs and the reward are not made here but by transforms on top
(:mod:`vpp.transforms`, assembled by :func:`vpp.make_env`), as DESIGN.md lays out.

Per step the env writes (all batched over ``B``):

=====================================  ===========================================================
key                                     meaning
=====================================  ===========================================================
``pose`` (6)                            x, y, z (m), yaw, pitch, roll (rad)
``pose_delta`` (6)                      the pose change in step units (:meth:`ActionSet.pose_delta`)
``new_roi``, ``new_occupied``,          cells whose belief label became ROI / occupied / free
``new_free`` (1, int64)
``collision`` (1, bool)                 the move was refused (wall or plant box); the pose stayed
``coverage/roi``, ``coverage/occupied``  found share of all true ROI / occupied cells
``coverage/roi_observable``,            found share of the observable ones (the paper's measure)
``coverage/occupied_observable``
``belief``                              the :class:`~vpp.world.BeliefMap`, **by reference** (non-tensor
                                        data, no copy), for the observation-map transform;
                                        :func:`vpp.make_env` drops it before anything reaches a
                                        collector or replay buffer
``reward`` (1)                          0 here; the reward transform writes the real one
``terminated``, ``done`` (1, bool)      every observable ROI cell has been found
=====================================  ===========================================================

Time limits are not the env's business: TorchRL's ``StepCounter`` adds ``truncated``, so
a learner bootstraps through them (the reference fed them to the learner as terminal).

A reset (all environments, or those flagged in ``"_reset"``) draws a scene from the
:class:`~vpp.envs.scenes.SceneSampler`, puts the camera at a random position outside
every plant box looking level in a random yaw, and takes the first frame, so the first
observation already shows what the camera sees.

>>> from vpp.scene import SceneConfig
>>> env = P3DEnv(num_envs=2, scene=SceneConfig(world_size=(1.5, 1.5, 1.0), resolution=0.05, num_plants=1), seed=0)
>>> td = env.rollout(3)
>>> td.batch_size, td["next", "pose"].shape
(torch.Size([2, 3]), torch.Size([2, 3, 6]))
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, NonTensor, Unbounded
from torchrl.envs import EnvBase

from vpp.envs.actions import ActionSet
from vpp.envs.scenes import EpisodeScene, SceneSampler
from vpp.scene.layout import SceneConfig
from vpp.sensor.camera import PinholeCamera
from vpp.sensor.depth_camera import DepthCamera
from vpp.sensor.kernels import pack_labels
from vpp.sensor.observability import ObservabilityConfig
from vpp.world.belief import KNOWN_BIT, BeliefMap, Mode
from vpp.world.grid import GridGeometry
from vpp.world.labels import Label

__all__ = ["P3DEnv"]

COVERAGE_KEYS = ("roi", "occupied", "roi_observable", "occupied_observable")


def _pad_rows(rows: list[torch.Tensor], device: torch.device) -> torch.Tensor:
    """1-D index tensors as one ``(B, K)`` tensor padded with -1."""
    width = max((int(r.numel()) for r in rows), default=0)
    out = torch.full((len(rows), width), -1, dtype=torch.long, device=device)
    for i, r in enumerate(rows):
        out[i, : r.numel()] = r.to(device)
    return out


class P3DEnv(EnvBase):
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
        scene_seed: the fixed scene's seed (default: the env's seed).
        scene_pool: draw scenes from this many seeds instead of fresh ones each episode.
        observability: how the observable cells are found.
        workspace_margin: the camera keeps this far (m) from the world's walls, floor and
            ceiling; a move that would come closer is refused.
        device: where the beliefs, poses and outputs live.
        seed: seeds scenes, start poses and depth noise (see :meth:`set_seed`).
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
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs!r}")
        super().__init__(device=torch.device(device), batch_size=torch.Size([num_envs]))
        self.scene_config = scene or SceneConfig()
        self.camera = camera or DepthCamera(PinholeCamera())
        self.actions = actions or ActionSet.standard()
        self.belief_mode: Mode = belief_mode
        self.fixed_scene = bool(fixed_scene)
        self.scene_seed = scene_seed
        self.workspace_margin = float(workspace_margin)
        observability = observability or ObservabilityConfig(max_range=self.camera.camera.max_range)
        self.sampler = SceneSampler(self.scene_config, pool=scene_pool, observability=observability)
        # The grid make_scene builds for this config.
        size, resolution = self.scene_config.world_size, self.scene_config.resolution
        self.geometry = GridGeometry.from_bounds((0.0, 0.0, 0.0), size, resolution)
        lower = torch.tensor(self.geometry.origin, dtype=torch.float64) + self.workspace_margin
        upper = torch.tensor(self.geometry.upper, dtype=torch.float64) - self.workspace_margin
        if not bool((lower < upper).all()):
            raise ValueError(f"workspace_margin {workspace_margin} m leaves no room in a world of {self.geometry.size}")
        self._lower, self._upper = lower.to(self.device), upper.to(self.device)

        B = num_envs
        self.belief = BeliefMap(self.geometry, B, mode=belief_mode, device=self.device)
        # The probabilistic belief does not hold the truth: keep it packed, once per scene.
        self._truth = (
            pack_labels(torch.zeros(B, *self.geometry.shape, dtype=torch.uint8)).to(self.device)
            if (belief_mode == "probabilistic")
            else None
        )
        self.pose = torch.zeros(B, 6, dtype=torch.float64, device=self.device)
        self._boxes = torch.zeros(B, 0, 2, 3, dtype=torch.float64, device=self.device)
        self._episodes: list[EpisodeScene | None] = [None] * B
        self._targets: dict[str, torch.Tensor] = {}
        self._last = self._blank_outputs()
        self._make_specs()
        self.set_seed(0 if seed is None else seed)

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        B, dev = self.batch_size, self.device
        count = Unbounded(shape=(*B, 1), dtype=torch.int64, device=dev)
        self.observation_spec = Composite(
            pose=Unbounded(shape=(*B, 6), dtype=torch.float32, device=dev),
            pose_delta=Unbounded(shape=(*B, 6), dtype=torch.float32, device=dev),
            new_roi=count.clone(),
            new_occupied=count.clone(),
            new_free=count.clone(),
            collision=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
            # Which actions would change the pose from here (see executable_actions).
            # TorchRL's QValueActor and EGreedyModule read it with action_mask_key.
            action_mask=Categorical(2, shape=(*B, len(self.actions)), dtype=torch.bool, device=dev),
            coverage=Composite(
                {k: Bounded(0.0, 1.0, shape=(*B, 1), dtype=torch.float32, device=dev) for k in COVERAGE_KEYS},
                shape=B,
            ),
            # The BeliefMap itself, by reference: a tensor spec would allocate bounds as big as the grid.
            belief=NonTensor(shape=B, device=dev),
            shape=B,
        )
        self.action_spec = Categorical(len(self.actions), shape=B, dtype=torch.int64, device=dev)
        self.reward_spec = Unbounded(shape=(*B, 1), dtype=torch.float32, device=dev)
        flag = Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev)
        self.done_spec = Composite(done=flag.clone(), terminated=flag.clone(), truncated=flag.clone(), shape=B)

    # ------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        seed = 0 if seed is None else int(seed)
        self._generator = torch.Generator().manual_seed(seed)
        self._noise = torch.Generator(device=self.device).manual_seed(seed + 1)
        fixed = self.scene_seed if self.scene_seed is not None else seed
        self.sampler.fixed_seed = fixed if self.fixed_scene else None
        self.sampler.pool_base = seed if self.scene_seed is None else int(self.scene_seed)

    # ------------------------------------------------------------------ reset
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        B = self.batch_size[0]
        mask = None if tensordict is None else tensordict.get("_reset", None)
        mask = torch.ones(B, dtype=torch.bool, device=self.device) if mask is None else mask.reshape(B).to(self.device)
        rows = torch.nonzero(mask).squeeze(-1)
        if rows.numel():
            self._start_episodes(rows)
        out = self._outputs(done=torch.zeros(B, 1, dtype=torch.bool, device=self.device))
        del out["reward"]  # a reset gives no reward
        return out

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
        self._targets = self._stack_targets()
        self.pose[rows] = self._start_poses(rows)
        if rows.numel() == self.batch_size[0]:
            self._scan(self.belief, self.pose, None)
        else:
            # The first frame of the reset rows only: scanned into a copy, so the other
            # environments' beliefs are untouched.
            part = self.belief.rows(rows)
            self._scan(part, self.pose[rows], rows)
            self.belief.set_rows(rows, part)
        for key in ("pose_delta", "new_roi", "new_occupied", "new_free", "collision"):
            self._last[key][rows] = 0

    def _stack_targets(self) -> dict[str, torch.Tensor]:
        """Per class: all target cells ``(B, K)`` (-1 padded), which are observable, totals."""
        out = {}
        for name in ("roi", "occupied"):
            padded = _pad_rows([getattr(e, name) for e in self._episodes], self.device)  # type: ignore[union-attr]
            observable = torch.zeros_like(padded, dtype=torch.bool)
            for i, episode in enumerate(self._episodes):
                seen = getattr(episode, name + "_is_observable")
                observable[i, : seen.numel()] = seen.to(self.device)
            out[name] = padded
            out[name + "_is_observable"] = observable
            out[name + "_total"] = (padded >= 0).sum(1)
            out[name + "_observable_total"] = observable.sum(1)
        return out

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
        """Uniform positions in the workspace outside every plant box; level, random yaw."""
        lower, upper = self._lower.cpu(), self._upper.cpu()
        boxes = self._boxes[rows].cpu()
        out = torch.zeros(rows.numel(), 6, dtype=torch.float64)
        for i in range(rows.numel()):
            for _attempt in range(10_000):
                p = lower + torch.rand(3, generator=self._generator, dtype=torch.float64) * (upper - lower)
                if not ((p >= boxes[i, :, 0]) & (p <= boxes[i, :, 1])).all(-1).any():
                    break
            else:
                raise ValueError("no free start position found: the plant boxes fill the workspace")
            out[i, :3] = p
            out[i, 3] = (torch.rand((), generator=self._generator, dtype=torch.float64) * 2 - 1) * math.pi
        return out.to(self.device)

    # ------------------------------------------------------------------ step
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").reshape(-1).to(device=self.device, dtype=torch.long)
        before = self.pose
        candidate = self.actions.apply(before, action)
        allowed = self.move_allowed(candidate[:, :3])
        blocked = self.actions.is_move(action) & ~allowed
        after = torch.where(blocked.unsqueeze(-1), before, candidate)
        self.pose = after
        self._scan(self.belief, after, None)
        self._last["pose_delta"] = self.actions.pose_delta(before, after).to(torch.float32)
        self._last["collision"] = blocked.unsqueeze(-1)
        coverage = self._coverage_counts()
        found_all = coverage["roi_observable"][1] > 0
        terminated = (found_all & (coverage["roi_observable"][0] >= coverage["roi_observable"][1])).unsqueeze(-1)
        return self._outputs(done=terminated, coverage=coverage)

    def move_allowed(self, position: torch.Tensor, env_index: torch.Tensor | None = None) -> torch.Tensor:
        """Whether camera positions ``(K, 3)`` lie in the workspace and outside every plant
        box of their environment (``env_index`` ``(K,)``, default: one row per env)."""
        boxes = self._boxes if env_index is None else self._boxes[env_index]
        inside = ((position >= self._lower) & (position <= self._upper)).all(-1)
        in_box = ((position[:, None] >= boxes[:, :, 0]) & (position[:, None] <= boxes[:, :, 1])).all(-1)
        return inside & ~in_box.any(-1)

    def executable_actions(self) -> torch.Tensor:
        """``(B, A)`` bool: which actions would change the camera pose from here.

        ``False`` for a move the env would refuse (out of the workspace, into a plant
        box) and for a pitch turn already at the pitch limit; both leave the camera
        where it is, which is how a greedy policy gets stuck. A yaw turn always
        changes the pose, so every row allows something.
        """
        return self.actions.changes_pose(self.pose, self.move_allowed)

    def _scan(self, belief: BeliefMap, pose: torch.Tensor, rows: torch.Tensor | None) -> None:
        """One frame per row of ``belief``; records the new-cell counts of those rows."""
        if self.belief_mode == "ideal":
            scan = self.camera.scan(belief, pose[:, :3], pose[:, 3:6], generator=self._noise)
        else:
            index = torch.arange(self.batch_size[0], device=self.device) if rows is None else rows
            scan = self.camera.scan(
                belief, pose[:, :3], pose[:, 3:6], ground_truth=self._truth, world_index=index, generator=self._noise
            )
        counts = scan.new_counts.to(self.device)
        target = slice(None) if rows is None else rows
        self._last["new_roi"][target] = counts[:, Label.ROI : Label.ROI + 1]
        self._last["new_occupied"][target] = counts[:, Label.OCCUPIED : Label.OCCUPIED + 1]
        self._last["new_free"][target] = counts[:, Label.FREE : Label.FREE + 1]

    # ------------------------------------------------------------------ outputs
    def _blank_outputs(self) -> dict[str, torch.Tensor]:
        B, dev = self.batch_size[0], self.device
        zero = torch.zeros(B, 1, dtype=torch.int64, device=dev)
        return {
            "pose_delta": torch.zeros(B, 6, dtype=torch.float32, device=dev),
            "new_roi": zero.clone(),
            "new_occupied": zero.clone(),
            "new_free": zero.clone(),
            "collision": torch.zeros(B, 1, dtype=torch.bool, device=dev),
        }

    def found_cells(self, name: str) -> torch.Tensor:
        """Flat indices ``(B, K)`` of the cells the belief holds ROI (``name="roi"``) or
        occupied (``"occupied"``: solid, not ROI), -1 elsewhere.

        This is what a pass over the whole belief would find, read faster: a cell is
        found only once observed, and an observed solid cell is one of the scene's
        target cells, so gathering the belief at the targets (as the coverage does)
        finds them all without reading the grid's millions of free and unknown cells.
        Planners use it; it tells them nothing the belief does not. (In
        ``probabilistic`` mode, cells wrongly believed solid outside the targets are not
        listed.)
        """
        if name not in ("roi", "occupied"):
            raise ValueError(f"found_cells: name must be 'roi' or 'occupied', got {name!r}")
        cells = self._targets[name]
        labels = self.belief.labels_at(cells)
        found = (labels == Label.ROI) if name == "roi" else (labels >= Label.OCCUPIED)
        return torch.where(found & (cells >= 0), cells, torch.full_like(cells, -1))

    def _coverage_counts(self) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Per coverage key: (found, total) ``(B,)`` of the ROI or occupied targets.

        One gather per class over all its true cells, split into the observable ones by a
        mask made at reset. In ``ideal`` mode a target cell is found once it is known (it
        then has its true label); in ``probabilistic`` mode its belief label must match.
        """
        out = {}
        for name, wanted in (("roi", Label.ROI), ("occupied", Label.OCCUPIED)):
            cells = self._targets[name]
            valid = cells >= 0
            if self.belief_mode == "ideal":
                found = torch.gather(self.belief.world, 1, cells.clamp(min=0)) >= KNOWN_BIT
            else:
                labels = self.belief.labels_at(cells)
                found = labels == wanted if wanted == Label.ROI else labels >= wanted
            found &= valid
            out[name] = (found.sum(1), self._targets[name + "_total"])
            observable = found & self._targets[name + "_is_observable"]
            out[name + "_observable"] = (observable.sum(1), self._targets[name + "_observable_total"])
        return out

    def _outputs(
        self, done: torch.Tensor, coverage: dict[str, tuple[torch.Tensor, torch.Tensor]] | None = None
    ) -> TensorDictBase:
        B = self.batch_size
        coverage = coverage if coverage is not None else self._coverage_counts()
        ratios = {
            k: (found.to(torch.float32) / total.clamp(min=1).to(torch.float32)).unsqueeze(-1)
            for k, (found, total) in coverage.items()
        }
        out = TensorDict(
            {
                "pose": self.pose.to(torch.float32),
                **{k: v.clone() for k, v in self._last.items()},
                "action_mask": self.executable_actions(),
                "coverage": TensorDict(ratios, batch_size=B),
                "reward": torch.zeros(*B, 1, dtype=torch.float32, device=self.device),
                "done": done.clone(),
                "terminated": done.clone(),
                "truncated": torch.zeros_like(done),
            },
            batch_size=B,
            device=self.device,
        )
        out.set_non_tensor("belief", self.belief)
        return out

    # ------------------------------------------------------------------ access
    def episode_scene(self, index: int) -> EpisodeScene:
        """The scene environment ``index`` is playing in (after a reset)."""
        episode = self._episodes[index]
        if episode is None:
            raise ValueError(f"environment {index} has not been reset yet")
        return episode
