"""pyproject.toml's hand-written package list: every folder of vpp/ is in it, and the configs ship.

The packages are listed by hand (``vpp.conf`` maps onto the top-level ``conf/`` folder, which
setuptools' discovery cannot express), so a new subpackage left off the list would be
missing from the wheel without any error at build time. These checks read the list as
setuptools does; they build nothing.
"""

from __future__ import annotations

import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
SETUPTOOLS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def _folder(package: str) -> Path:
    """Where setuptools looks for ``package``: the longest ``package-dir`` entry that maps it."""
    mapping = SETUPTOOLS.get("package-dir", {})
    parts = package.split(".")
    for n in range(len(parts), -1, -1):
        prefix = ".".join(parts[:n])
        if prefix in mapping:
            return ROOT / mapping[prefix] / Path(*parts[n:])
    return ROOT / Path(*parts)


def test_every_folder_of_vpp_is_a_listed_package():
    listed = set(SETUPTOOLS["packages"])
    # Any folder holding Python files, with or without __init__.py: a folder without one
    # would be left out of the wheel silently.
    folders = {p.parent for p in (ROOT / "vpp").rglob("*.py") if "__pycache__" not in p.parts}
    found = {".".join(f.relative_to(ROOT).parts) for f in folders}
    assert not found - listed, f"folders of vpp/ missing from pyproject's packages: {sorted(found - listed)}"
    assert all((f / "__init__.py").is_file() for f in folders), "every folder of vpp/ needs an __init__.py"


def test_every_listed_package_is_a_folder_with_an_init():
    for package in SETUPTOOLS["packages"]:
        assert (_folder(package) / "__init__.py").is_file(), f"{package} -> {_folder(package)} has no __init__.py"


def test_every_config_file_ships_with_vpp_conf():
    conf = _folder("vpp.conf")
    assert conf == ROOT / "conf"
    shipped = {p for pattern in SETUPTOOLS["package-data"]["vpp.conf"] for p in conf.glob(pattern)}
    configs = {p for p in conf.rglob("*") if p.is_file() and p.suffix != ".py" and "__pycache__" not in p.parts}
    assert configs, "conf/ holds no config file"
    assert not configs - shipped, f"not matched by package-data: {sorted(str(p) for p in configs - shipped)}"


def test_every_data_file_of_vpp_ships():
    # vpp/data holds no Python file (the pretrained policy), so only package-data ships it
    data = ROOT / "vpp" / "data"
    files = {p for p in data.rglob("*") if p.is_file()}
    assert files, "vpp/data holds no file (the pretrained policy ships there)"
    shipped = {p for pattern in SETUPTOOLS["package-data"]["vpp"] for p in (ROOT / "vpp").glob(pattern)}
    assert not files - shipped, f"not matched by package-data: {sorted(str(p) for p in files - shipped)}"
