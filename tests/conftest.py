"""Shared fixtures.

The real plant data lives in ``../shared/data`` beside the repository (it is not part of
the package). Tests that need it take the ``vg07_6`` fixture and are skipped, with the
path in the reason, only where that folder is absent.
"""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def vg07_6() -> Path:
    """Folder with VG07_6.binvox, VG07_6_fruits.binvox, VG07_6_fruits_0.01.bt, VG07_6_rois.yaml."""
    folder = SHARED_DATA / "vg07_6"
    if not folder.is_dir():
        pytest.skip(f"shared plant data not found at {folder} (expected ../shared/data beside the repo)")
    return folder
