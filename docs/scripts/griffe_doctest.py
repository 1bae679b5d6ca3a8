"""A Griffe extension for the API pages: vpp's docstrings as Markdown.

vpp's docstrings are Google style, with three habits from Sphinx that Markdown does not know:

- usage examples (``>>>`` lines, run by ``tests/test_docstrings.py``) written straight into
  the text, which Markdown would render as nested block quotes. Each such block, at the
  docstring's own indentation, is wrapped in a ``pycon`` code fence. Examples inside a
  Google ``Examples:`` section are left to Griffe's parser, which already renders them.
- reST literal blocks: a paragraph ending in ``::`` before an indented block. The block
  is already a Markdown code block; the marker becomes ``:`` (nothing after a space), as
  Sphinx shows it.
- reST roles such as ``:class:`~vpp.world.grid.LabelGrid```. Each becomes an optional
  cross-reference: a link to the object's entry where the API pages document it, plain code
  otherwise (no warning either way). Names are resolved in the docstring's scope, as Sphinx
  does; a leading ``~`` shows only the last component.

Only the docstrings' text as the docs see it changes; the source files are left alone.
Loaded through the mkdocstrings handler's ``extensions`` option in ``mkdocs.yml`` (the
path is relative to it), so every ``:::`` block of the site gets it.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const|term):`(?P<target>[^`]+)`")
FENCE = re.compile(r"^\s*(```|~~~)")
SECTION = re.compile(r"^[A-Za-z][A-Za-z ]*:\s*$")


def fence_doctests(text: str) -> str:
    """Wrap every run of ``>>>`` lines (with their output) in a pycon fence.

    A run starts at a line whose text begins with ``>>>`` and ends at the first blank line
    or dedent, as doctest reads it; the fence keeps the run's indentation, so a run inside
    a Google admonition (``Example:``, ``Note:``) is fenced there. Runs inside an
    ``Examples:`` section, which Griffe parses itself, and lines already inside a code
    fence are left alone.

    >>> fence_doctests("Text.\\n>>> 1 + 1\\n2\\n\\nMore.").splitlines()
    ['Text.', '', '```pycon', '>>> 1 + 1', '2', '```', '', 'More.']
    """
    out: list[str] = []
    in_fence = False
    section = ""  # the Google section the current line is in ("" for plain text)
    indent: str | None = None  # the open run's indentation
    for line in text.splitlines():
        stripped = line.lstrip()
        if indent is not None and (not stripped or not line.startswith(indent)):
            out += [f"{indent}```", ""] if not stripped else [f"{indent}```"]
            indent = None
            if not stripped:
                continue
        if stripped and not line[0].isspace():
            section = line.rstrip()[:-1].strip().lower() if SECTION.match(line) else ""
        if indent is None and FENCE.match(line):
            in_fence = not in_fence
        elif not in_fence and indent is None and stripped.startswith(">>>") and section != "examples":
            indent = line[: len(line) - len(stripped)]
            if out and out[-1].strip() and out[-1].startswith(indent) and not out[-1][len(indent)].isspace():
                out.append("")  # a paragraph at the run's own indentation ends before the fence
            out.append(f"{indent}```pycon")
        out.append(line)
    if indent is not None:
        out.append(f"{indent}```")
    return "\n".join(out)


def literal_blocks(text: str) -> str:
    """Drop reST's ``::`` literal-block markers before indented blocks, as Sphinx shows them.

    >>> literal_blocks("A header::\\n\\n    #binvox 1\\nAn end ::\\n\\n    data").splitlines()
    ['A header:', '', '    #binvox 1', 'An end', '', '    data']
    """
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if not line.rstrip().endswith("::") or line.rstrip().endswith(":::"):
            continue
        after = next((later for later in lines[i + 1 :] if later.strip()), "")
        indent = len(line) - len(line.lstrip())
        if len(after) - len(after.lstrip()) >= indent + 4:
            stripped = line.rstrip()[:-2]
            lines[i] = stripped.rstrip() if stripped.endswith(" ") else f"{stripped}:"
    return "\n".join(lines)


def _resolve(obj: griffe.Object, target: str) -> str:
    """The canonical path ``target`` names in ``obj``'s scope (``target`` itself where unknown)."""
    target = target.lstrip(".")
    head, _, rest = target.partition(".")
    path = target
    if head != obj.package.name:
        scope: griffe.Object | None = obj
        while scope is not None:
            try:
                found = scope.resolve(head)
            except (griffe.NameResolutionError, griffe.AliasResolutionError):
                scope = scope.parent
                continue
            path = f"{found}.{rest}" if rest else found
            break
    try:  # follow re-exports (vpp.envs.ActionSet -> vpp.envs.actions.ActionSet)
        return obj.modules_collection[path].canonical_path
    except (KeyError, ValueError, griffe.AliasResolutionError, griffe.CyclicAliasError):
        return path


def link_roles(text: str, obj: griffe.Object) -> str:
    """Replace reST roles with optional autorefs cross-references (inline HTML)."""

    def replace(match: re.Match[str]) -> str:
        target = match["target"].strip()
        if "<" in target and target.endswith(">"):  # :class:`title <target>`
            title, _, target = target[:-1].partition("<")
            title, target = title.strip(), target.strip()
        else:
            title = target.lstrip("~").rsplit(".", 1)[-1] if target.startswith("~") else target
            target = target.lstrip("~")
        identifier = _resolve(obj, target)
        return f'<autoref identifier="{html.escape(identifier)}" optional><code>{html.escape(title)}</code></autoref>'

    return ROLE.sub(replace, text)


def _objects(obj: griffe.Object):
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from _objects(member)


class DoctestsAndRoles(griffe.Extension):
    """Rewrite each docstring's text once the whole package is loaded (names resolve then)."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        for obj in _objects(pkg):
            if obj.docstring is not None:
                obj.docstring.value = link_roles(literal_blocks(fence_doctests(obj.docstring.value)), obj)
