"""File formats for voxel worlds: OctoMap ``.bt``, binvox, and triangle meshes.

Every reader returns a :class:`~vpp.world.grid.LabelGrid` and raises
:class:`FileFormatError` (a ``ValueError``) naming the file on malformed input; writers
replace their target atomically.

>>> from vpp.world.io import crop, read_binvox, resample
>>> plant = read_binvox("VG07_6.binvox")  # doctest: +SKIP
>>> plant_1cm = crop(resample(plant, 0.01, scale=0.0254, samples=2))  # inches to metres  # doctest: +SKIP
"""

from vpp.world.io.binvox import read_binvox, write_binvox
from vpp.world.io.bt import read_bt, write_bt
from vpp.world.io.errors import FileFormatError
from vpp.world.io.mesh import load_mesh, voxelize
from vpp.world.io.resample import crop, resample

__all__ = [
    "FileFormatError",
    "crop",
    "load_mesh",
    "read_binvox",
    "read_bt",
    "resample",
    "voxelize",
    "write_binvox",
    "write_bt",
]
