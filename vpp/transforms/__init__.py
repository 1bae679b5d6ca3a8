"""TorchRL transforms that turn the environments' raw state into the agents' observations."""

from vpp.transforms.backtrack_mask import BacktrackMask
from vpp.transforms.observation_map import ObservationMap, shares_from_counts, sphere_directions
from vpp.transforms.pose_history import AbsolutePose, PoseHistory
from vpp.transforms.reward import REWARD_TERMS, ExplorationReward, RewardTerm, reward_term
from vpp.transforms.visit_map import VisitMap

__all__ = [
    "REWARD_TERMS",
    "AbsolutePose",
    "BacktrackMask",
    "ExplorationReward",
    "ObservationMap",
    "PoseHistory",
    "RewardTerm",
    "VisitMap",
    "reward_term",
    "shares_from_counts",
    "sphere_directions",
]
