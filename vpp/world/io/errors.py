"""Errors raised by the file readers, and the helpers they share to report them.

Every reader in :mod:`vpp.world.io` turns a malformed file into :class:`FileFormatError`
(a ``ValueError``) whose message names the file and what is wrong, so callers need to
catch one exception type and users see which file to fix.

>>> str(FileFormatError("plant.bt", "bad header line 'id Foo'"))
"plant.bt: bad header line 'id Foo'"
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path


class FileFormatError(ValueError):
    """A file that does not follow its format; ``path`` and ``reason`` are kept as attributes."""

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


def read_bytes(path: str | os.PathLike[str]) -> bytes:
    """The whole content of ``path``; a missing file raises ``FileNotFoundError`` naming it."""
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"no such file: {path}") from None
    except IsADirectoryError:
        raise FileFormatError(path, "is a directory, not a file") from None


def header_lines(path: str | os.PathLike[str], data: bytes, pos: int) -> Iterator[tuple[str, int]]:
    """The non-empty ASCII text lines of a header from byte ``pos`` on, each with the offset after it.

    The caller stops at its end-of-header keyword; running out of lines first, or a line
    that is not ASCII, raises :class:`FileFormatError`.
    """
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            raise FileFormatError(path, "header has no 'data' line")
        try:
            line = data[pos:end].decode("ascii").strip()
        except UnicodeDecodeError:
            raise FileFormatError(path, f"non-ASCII bytes in header line {data[pos:end][:80]!r}") from None
        pos = end + 1
        if line:
            yield line, pos


def atomic_write(path: str | os.PathLike[str], write: Callable[[object], None]) -> None:
    """Call ``write(binary_file)`` on a temporary file beside ``path``, then move it into place.

    Readers (or a crash half-way) never see a half-written file: ``os.replace`` is atomic
    on one file system, and the temporary file is removed if ``write`` fails.
    """
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        # mkstemp makes the file private (0600); give it the usual mode, or keep the old file's.
        os.chmod(tmp, target.stat().st_mode & 0o7777 if target.exists() else 0o644)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
