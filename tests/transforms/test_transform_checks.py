"""The per-transform checklist itself: every transform of the package has one, and a check
is written or declared not applicable with a reason, never left out silently."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import ClassVar

import pytest
from _transform_checks import CHECKS, TransformChecks
from torchrl.envs import Transform

import vpp.transforms
from vpp.transforms import PoseHistory


def _checklists() -> list[type[TransformChecks]]:
    """The TransformChecks subclasses of the test modules beside this one."""
    for path in sorted(Path(__file__).parent.glob("test_*.py")):
        importlib.import_module(path.stem)
    return [cls for cls in TransformChecks.__subclasses__() if "<locals>" not in cls.__qualname__]


def test_every_transform_of_the_package_has_its_checklist():
    exported = [getattr(vpp.transforms, name) for name in vpp.transforms.__all__]
    transforms = {t.__name__ for t in exported if isinstance(t, type) and issubclass(t, Transform)}
    checked = {cls.__name__.removeprefix("Test").removesuffix("Checks") for cls in _checklists()}
    assert transforms and transforms == checked
    assert all(hasattr(cls, name) for cls in _checklists() for name in CHECKS)


def test_a_check_neither_written_nor_declared_fails_naming_it():
    class Forgetful(TransformChecks):
        make_transform = classmethod(lambda cls, geometry: PoseHistory(3))

    with pytest.raises(NotImplementedError, match="write test_transform_rb or give the reason"):
        Forgetful().test_transform_rb()


def test_a_declared_check_is_skipped_with_its_reason():
    class Declared(TransformChecks):
        not_applicable: ClassVar[dict[str, str]] = {"test_transform_rb": "no buffer for this one"}

    with pytest.raises(pytest.skip.Exception, match="not applicable: no buffer for this one"):
        Declared().test_transform_rb()


def test_a_check_both_written_and_declared_or_misnamed_is_refused():
    with pytest.raises(TypeError, match="both writes and declares"):

        class Both(TransformChecks):
            not_applicable: ClassVar[dict[str, str]] = {"test_transform_rb": "none"}

            def test_transform_rb(self):
                pass

    with pytest.raises(TypeError, match="names no check"):

        class Misnamed(TransformChecks):
            not_applicable: ClassVar[dict[str, str]] = {"test_transform_replay": "none"}
