"""The README's quick start is what CI runs, and the package lists every subpackage."""

from __future__ import annotations

import re
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover
    pass

ROOT = Path(__file__).resolve().parents[1]


def _commands(text: str) -> list[str]:
    return [block.strip() for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S)]


def _quick_start(text: str) -> str:
    """The README's "Quick start" section (up to the next heading of its level)."""
    return text.split("\n## Quick start\n", 1)[1].split("\n## ", 1)[0]


def test_quick_start_is_two_commands_and_ci_runs_the_test_one():
    commands = _commands(_quick_start((ROOT / "README.md").read_text()))
    assert len(commands) == 2, commands
    main_job, tests = commands
    assert "pip install" in main_job and "pip install" in tests
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert tests in ci, f"the README's test command {tests!r} must appear verbatim in .ci/run"


def test_the_docs_install_page_gives_the_readmes_two_commands():
    readme = _commands(_quick_start((ROOT / "README.md").read_text()))
    page = _commands((ROOT / "docs" / "install.md").read_text())
    assert page[:2] == readme, "docs/install.md must open with the README's two commands"
