"""Cell labels shared by the ground truth and the belief.

The numeric codes are the reference implementation's, so its data and figures compare
directly: unknown 0, free 1, occupied 2, ROI 3. A ground-truth grid never holds
``UNKNOWN``; a belief starts as all ``UNKNOWN``.
"""

from __future__ import annotations

from enum import IntEnum


class Label(IntEnum):
    """Semantic label of one voxel.

    >>> int(Label.ROI)
    3
    >>> Label(2).name
    'OCCUPIED'
    """

    UNKNOWN = 0
    FREE = 1
    OCCUPIED = 2
    ROI = 3


#: Labels that stop a camera ray (the ray's hit cell takes this label).
SOLID_LABELS: tuple[Label, ...] = (Label.OCCUPIED, Label.ROI)

#: Number of distinct labels (the observation map's class axis).
NUM_LABELS = len(Label)
