"""Large CPU tensors backed by transparent huge pages.

Ray casting walks a 24 M-cell grid per environment along lines: a step along x or y jumps
60 kB or 150 B, so with 4 kB pages almost every step misses the TLB. Asking the kernel
for 2 MB pages (``madvise(MADV_HUGEPAGE)``, honoured when transparent huge pages are in
``madvise`` or ``always`` mode) makes the whole grid fit the TLB; on this project's
2-core machine it halves the camera update. Elsewhere (no Linux, CUDA tensors, small
tensors, the call refused) this is a plain allocation.

>>> t = zeros_huge((4, 1 << 20), torch.uint8, "cpu")
>>> t.shape, int(t.sum())
(torch.Size([4, 1048576]), 0)
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import sys

import torch

_MADV_HUGEPAGE = 14
_PAGE = 4096
_MIN_BYTES = 4 << 20  # below a couple of huge pages there is nothing to gain
_libc = None


def _madvise_huge(tensor: torch.Tensor) -> bool:
    global _libc
    if _libc is None:
        _libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    ptr = tensor.data_ptr()
    start = ptr & ~(_PAGE - 1)  # madvise wants a page-aligned start
    length = tensor.numel() * tensor.element_size() + (ptr - start)
    return _libc.madvise(ctypes.c_void_p(start), ctypes.c_size_t(length), _MADV_HUGEPAGE) == 0


def zeros_huge(shape: tuple[int, ...], dtype: torch.dtype, device: torch.device | str) -> torch.Tensor:
    """``torch.zeros`` that, for large CPU tensors on Linux, asks for huge pages first."""
    device = torch.device(device)
    tensor = torch.empty(shape, dtype=dtype, device=device)
    large = tensor.numel() * tensor.element_size() >= _MIN_BYTES
    if device.type == "cpu" and sys.platform.startswith("linux") and large:
        with contextlib.suppress(OSError):  # no libc or no madvise: a plain allocation
            _madvise_huge(tensor)  # before the first touch, so the pages are faulted in huge
    return tensor.zero_()
