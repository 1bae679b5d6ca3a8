"""The docs' configuration reference (docs/reference/config.md) lists every config key."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parents[2]
CONF = ROOT / "conf"
PAGE = ROOT / "docs" / "reference" / "config.md"
SCRIPT = ROOT / "docs" / "scripts" / "config_reference.py"
CONFIG_FILES = sorted(p.relative_to(CONF).as_posix() for p in CONF.rglob("*.yaml"))


def _generator():
    spec = importlib.util.spec_from_file_location("config_reference", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def _flat_keys(value, prefix: str = "") -> list[str]:
    """Dotted paths of every leaf (lists and empty mappings are leaves)."""
    if isinstance(value, dict) and value:
        return [key for name, item in value.items() for key in _flat_keys(item, f"{prefix}{name}.")]
    return [prefix.removesuffix(".")]


def _sections(page: str) -> list[str]:
    """The page cut at its headings (lines starting with ``#`` outside code fences)."""
    sections, current, fenced = [], [], False
    for line in page.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        if line.startswith("#") and not fenced:
            sections.append("\n".join(current))
            current = []
        current.append(line)
    sections.append("\n".join(current))
    return sections


def test_page_is_up_to_date():
    expected = _generator().config_reference()
    assert PAGE.is_file(), f"{PAGE.relative_to(ROOT)} is missing: run `python docs/scripts/config_reference.py`"
    assert PAGE.read_text() == expected, (
        f"{PAGE.relative_to(ROOT)} is out of date with conf/: run `python docs/scripts/config_reference.py`"
    )


def test_the_config_files_are_found():
    assert {"train.yaml", "evaluate.yaml", "demo.yaml", "agent/ddqn_per.yaml", "env/actions/reference.yaml"} <= set(
        CONFIG_FILES
    )


@pytest.mark.parametrize("name", CONFIG_FILES)
def test_every_key_of_every_config_file_is_on_the_page(name):
    config = OmegaConf.to_container(OmegaConf.load(CONF / name), resolve=False)
    keys = _flat_keys(config) if config else []
    marker = re.compile(rf"^`conf/{re.escape(name)}`", re.M)
    sections = [s for s in _sections(PAGE.read_text()) if marker.search(s)]
    assert len(sections) == 1, f"the page has {len(sections)} sections for conf/{name}, expected 1"
    missing = [key for key in keys if f"| `{key}` |" not in sections[0]]
    assert not missing, f"conf/{name}: keys missing from its section of {PAGE.name}: {missing}"
