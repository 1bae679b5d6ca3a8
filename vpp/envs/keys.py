"""The names of what the environments write, in one place.

Every env of :mod:`vpp.envs` writes the same keys (:class:`~vpp.envs.base.ViewPlanningEnvBase`
makes them), and transforms, planners, the trainer, the evaluation runner and the plots
read them from here rather than spelling them out, as TorchRL's losses keep theirs in an
``_AcceptedKeys`` dataclass (``torchrl/objectives/dqn.py``).

>>> KEYS.new_roi, KEYS.roi_coverage
('new_roi', ('coverage', 'roi_observable'))
>>> COVERAGE_KEYS
('roi', 'occupied', 'roi_observable', 'occupied_observable')
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["COVERAGE_KEYS", "KEYS", "EnvKeys"]


@dataclass(frozen=True)
class EnvKeys:
    """The env's output keys (all batched over the env's ``B``).

    Attributes:
        pose: ``(6,)`` x, y, z (m), yaw, pitch, roll (rad) of the camera.
        pose_delta: ``(6,)`` the pose change of the last step in step units.
        new_roi: ``(1,)`` int64: cells whose belief label became ROI in the last step.
        new_occupied: ``(1,)`` as ``new_roi`` for occupied (solid, not ROI).
        new_free: ``(1,)`` as ``new_roi`` for free.
        collision: ``(1,)`` bool: the last move was refused; the pose stayed.
        action_mask: ``(A,)`` bool: which actions would change the pose from here.
        coverage: the sub-tensordict of found shares (its entries: :data:`COVERAGE_KEYS`).
        roi, occupied: found share of all true ROI / occupied cells (entries of ``coverage``).
        roi_observable, occupied_observable: found share of the cells the camera can
            see at all (the paper's measure; entries of ``coverage``).
        belief: the :class:`~vpp.world.BeliefMap`, by reference (non-tensor data).
        sim_time: ``(1,)`` simulated seconds of the episode (envs with a clock: the arm
            env, the P3D env with ``clock``).
        move_time: ``(1,)`` simulated seconds the last step's action took (0 when it was
            refused; envs with a clock).
    """

    pose: str = "pose"
    pose_delta: str = "pose_delta"
    new_roi: str = "new_roi"
    new_occupied: str = "new_occupied"
    new_free: str = "new_free"
    collision: str = "collision"
    action_mask: str = "action_mask"
    coverage: str = "coverage"
    roi: str = "roi"
    occupied: str = "occupied"
    roi_observable: str = "roi_observable"
    occupied_observable: str = "occupied_observable"
    belief: str = "belief"
    sim_time: str = "sim_time"
    move_time: str = "move_time"

    @property
    def new_counts(self) -> tuple[str, str, str]:
        """The three new-cell count keys: ROI, occupied, free."""
        return (self.new_roi, self.new_occupied, self.new_free)

    @property
    def roi_coverage(self) -> tuple[str, str]:
        """The nested key of the paper's ROI measure: ``("coverage", "roi_observable")``."""
        return (self.coverage, self.roi_observable)

    @property
    def occupied_coverage(self) -> tuple[str, str]:
        """The nested key ``("coverage", "occupied_observable")``."""
        return (self.coverage, self.occupied_observable)


#: The one instance everything reads.
KEYS = EnvKeys()

#: The entries of ``coverage``: all true cells, then the observable ones.
COVERAGE_KEYS: tuple[str, str, str, str] = (KEYS.roi, KEYS.occupied, KEYS.roi_observable, KEYS.occupied_observable)
