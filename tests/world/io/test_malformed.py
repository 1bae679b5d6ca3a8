"""Malformed files: every reader returns a grid or raises a ValueError naming the file, nothing else.

Hypothesis corrupts small files the tests make (byte flips, truncation, insertions, random
tails): a binvox of the tests' own writer, a ``.bt`` that OctoMap's binvox2bt wrote from it
(tests/conftest.py), and a small mesh; example counts are kept low so the suite stays fast.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vpp.world import LabelGrid
from vpp.world.io import FileFormatError, load_mesh, read_binvox, read_bt

FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
# Size guards low enough that a corrupted size field cannot make a test allocate gigabytes.
MAX_CELLS = 20_000_000


@st.composite
def corruptions(draw, size: int, header: int) -> list[tuple[str, int, bytes]]:
    """A few edits of a file of ``size`` bytes, biased towards its first ``header`` bytes."""
    edits = []
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "flip_header", "truncate", "insert", "tail"]))
        if kind == "flip_header":
            kind, pos = "flip", draw(st.integers(0, header - 1))
        else:
            pos = draw(st.integers(0, size - 1))
        edits.append((kind, pos, draw(st.binary(min_size=1, max_size=8))))
    return edits


def apply(data: bytes, edits: list[tuple[str, int, bytes]]) -> bytes:
    out = bytearray(data)
    for kind, pos, blob in edits:
        pos = min(pos, max(len(out) - 1, 0))
        if kind == "flip" and out:
            out[pos] ^= blob[0] or 0xFF
        elif kind == "truncate":
            del out[pos:]
        elif kind == "insert":
            out[pos:pos] = blob
        elif kind == "tail":
            out += blob
    return bytes(out)


def check(reader, path: Path) -> None:
    """``reader(path)`` gives a grid, or a ValueError whose message names the file."""
    try:
        result = reader(path)
    except ValueError as exc:
        assert str(path) in str(exc), str(exc)
    else:
        assert isinstance(result, LabelGrid)


def header_length(data: bytes) -> int:
    return data.index(b"data\n") + len(b"data\n")


@pytest.fixture(scope="module")
def bt_file(fruit_bt) -> bytes:
    """A real OctoMap file: binvox2bt's map of the tests' fruit binvox."""
    return fruit_bt.read_bytes()


@pytest.fixture(scope="module")
def binvox_file(fruit_files) -> bytes:
    return fruit_files.binvox.read_bytes()


@FUZZ
@given(data=st.data())
def test_corrupted_bt(tmp_path, bt_file, data):
    original = bt_file
    path = tmp_path / "corrupt.bt"
    path.write_bytes(apply(original, data.draw(corruptions(len(original), header_length(original)))))
    check(lambda p: read_bt(p, max_cells=MAX_CELLS), path)


@FUZZ
@given(data=st.data())
def test_corrupted_binvox(tmp_path, binvox_file, data):
    original = binvox_file
    path = tmp_path / "corrupt.binvox"
    path.write_bytes(apply(original, data.draw(corruptions(len(original), header_length(original)))))
    check(lambda p: read_binvox(p, max_cells=MAX_CELLS), path)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(tree=st.binary(max_size=400), size=st.integers(0, 300))
def test_random_bt_tree(tmp_path, tree, size):
    path = tmp_path / "random.bt"
    path.write_bytes(b"# Octomap OcTree binary file\nid OcTree\nsize %d\nres 0.05\ndata\n" % size + tree)
    check(lambda p: read_bt(p, max_cells=MAX_CELLS), path)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(runs=st.binary(max_size=400), dim=st.integers(1, 12))
def test_random_binvox_runs(tmp_path, runs, dim):
    path = tmp_path / "random.binvox"
    path.write_bytes(b"#binvox 1\ndim %d %d %d\ntranslate 0 0 0\nscale 1\ndata\n" % (dim, dim, dim) + runs)
    check(read_binvox, path)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=st.binary(max_size=300), suffix=st.sampled_from([".bt", ".binvox"]))
def test_random_bytes(tmp_path, blob, suffix):
    path = tmp_path / f"random{suffix}"
    path.write_bytes(blob)
    check(lambda p: read_bt(p, max_cells=MAX_CELLS) if suffix == ".bt" else read_binvox(p), path)


@pytest.fixture(scope="module")
def small_meshes() -> dict[str, bytes]:
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.05)
    return {suffix: mesh.export(file_type=suffix[1:]) for suffix in (".obj", ".ply", ".stl", ".off")}


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(suffix=st.sampled_from([".obj", ".ply", ".stl", ".off"]), data=st.data())
def test_corrupted_mesh(tmp_path, small_meshes, suffix, data):
    original = small_meshes[suffix]
    original = original.encode() if isinstance(original, str) else original
    path = tmp_path / f"corrupt{suffix}"
    path.write_bytes(apply(original, data.draw(corruptions(len(original), min(len(original), 200)))))
    check(lambda p: load_mesh(p, 0.02, fill=True, max_cells=1_000_000), path)


def _assert_errors(tmp_path: Path, cases: list[tuple[str, bytes, Callable[[Path], object], str]]) -> None:
    """Each case's file makes its reader raise a FileFormatError naming the file, then the reason."""
    for name, content, reader, reason in cases:
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(FileFormatError, match=re.escape(str(path)) + ".*" + re.escape(reason)):
            reader(path)


def test_specific_bt_errors_name_the_problem(tmp_path, bt_file):
    bt = bt_file
    size = int(re.search(rb"\nsize (\d+)\n", bt).group(1))
    magic = b"# Octomap OcTree binary file\n"
    assert bt.startswith(magic) and b"res 0.01\n" in bt
    _assert_errors(
        tmp_path,
        [
            ("a.bt", b"# Octomap OcTree file\n" + bt[len(magic) :], read_bt, "not an OctoMap binary file"),
            ("b.bt", bt.replace(b"id OcTree\n", b""), read_bt, "lacks the 'id' line"),
            ("c.bt", bt.replace(b"res 0.01", b"res -1"), read_bt, "resolution must be positive"),
            ("d.bt", bt.replace(b"id OcTree", b"id CountingOcTree"), read_bt, "unsupported tree type"),
            ("e.bt", bt[:-7], read_bt, "truncated"),
            ("f.bt", bt + b"\x00\x00", read_bt, "trailing garbage"),
            (
                "g.bt",
                bt.replace(b"size %d" % size, b"size %d" % (size + 1)),
                read_bt,
                f"size {size + 1} but the tree has {size}",
            ),
            (
                "h.bt",
                b"# Octomap OcTree binary file\nid OcTree\nsize 17\nres 1\ndata\n" + b"\x03\x00" * 17,
                read_bt,
                "depth 16",
            ),
        ],
    )


def test_specific_binvox_errors_name_the_problem(tmp_path, binvox_file):
    binvox = binvox_file
    assert b"\ndim 32 32 32\n" in binvox and b"\nscale 0.32\n" in binvox
    assert binvox[-1] < 255, "the last run must be short, for the count overflow below"
    _assert_errors(
        tmp_path,
        [
            ("a.binvox", b"#binvox 2\n" + binvox[10:], read_binvox, "not a binvox v1 file"),
            ("b.binvox", binvox.replace(b"scale 0.32\n", b""), read_binvox, "lacks the 'scale' line"),
            ("c.binvox", binvox.replace(b"dim 32 32 32", b"dim 32 32"), read_binvox, "wrong dim"),
            ("d.binvox", binvox[:-2], read_binvox, "truncated"),
            ("e.binvox", binvox[:-1], read_binvox, "odd number of bytes"),
            ("f.binvox", binvox + b"\x00\x05", read_binvox, "trailing garbage"),
            ("g.binvox", binvox[:-1] + b"\xff", read_binvox, "count overflow"),
            ("h.binvox", binvox[:-2] + b"\x07" + binvox[-1:], read_binvox, "value 7"),
            ("i.binvox", binvox.replace(b"translate", b"translate\xff"), read_binvox, "non-ASCII"),
        ],
    )


def test_missing_files_name_the_path(tmp_path):
    for reader in (read_bt, read_binvox):
        with pytest.raises(FileNotFoundError, match="absent"):
            reader(tmp_path / "absent")
