"""The hot kernel: batched exact voxel traversal of camera rays, in NVIDIA Warp.

One kernel source serves both devices. On CUDA a launch runs one thread per ray; on the
CPU Warp runs a launch on one thread, so :func:`cast_rays` splits the environments into
chunks and launches them from a thread pool (Warp releases the GIL while a CPU kernel
runs). Chosen over numba by measurement (see ``benchmarks/camera.py`` and the docs'
performance page): as fast as a numba ``prange`` kernel and within about 20 % of the same
loop in C (gcc -O3) on 2 CPU cores, and the same source runs on CUDA, where numba would
need a second kernel.

Storage contract (owned by :class:`vpp.world.belief.BeliefMap`): a world is a
``(G, N)`` uint8 tensor, ``N`` a multiple of 4, one byte per cell in C order, whose low two
bits are the cell's label code and whose bit 7 is the *known* flag. A plain ground-truth
label grid is a valid world with no cell known. When ``mark`` is set, every cell a ray
passes or stops in gets its known flag set; a cell whose flag this launch set is counted
once, under its label, however many rays pass it. On CUDA the rays of one environment run
in parallel, so the flag is set with an atomic OR on the 32-bit word holding the byte,
whose returned old value says which ray was first; on the CPU one thread walks all rays of
an environment and a plain store suffices. The kernel is specialised for both choices
(``wp.static``), so neither is decided per cell.

A second kernel, :func:`segment_histogram`, walks the same rays to a fixed distance
without stopping and counts the belief labels of the cells passed per distance segment
(the egocentric observation map of :mod:`vpp.transforms.observation_map`). It writes
only its own ray's row, so it needs no atomics on either device.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import torch
import warp as wp

from vpp.world.belief import CODE_MIN, CODE_MISS, CODE_ZERO, KNOWN_BIT, LABEL_MASK, SCAN_FLAG
from vpp.world.grid import GridGeometry
from vpp.world.memory import zeros_huge

# Silence Warp's start-up banner, per-module build lines and the no-CUDA-driver warning on CPU machines.
wp.config.log_level = wp.LOG_ERROR

_FAR = 1.0e300  # "no boundary ahead" on an axis the ray does not move along
KNOWN_BIT = wp.constant(KNOWN_BIT)
LABEL_MASK = wp.constant(LABEL_MASK)
SCAN_FLAG = wp.constant(SCAN_FLAG)
CODE_ZERO = wp.constant(CODE_ZERO)
CODE_MISS = wp.constant(CODE_MISS)
CODE_MIN = wp.constant(CODE_MIN)

_init_lock = threading.Lock()
_initialised = False
_pool: ThreadPoolExecutor | None = None


def _ensure_warp() -> None:
    global _initialised
    with _init_lock:
        if not _initialised:
            wp.init()
            _initialised = True


@wp.func
def _clip_to_slab(span: wp.vec2d, o: wp.float64, d: wp.float64, n: int) -> wp.vec2d:
    """``span`` (ray parameters ``[t0, t1)``) cut to the slab ``0 <= o + t d < n`` of one axis.

    A ray parallel to the slab is inside it for every ``t`` or for none (empty span).
    """
    zero = wp.float64(0.0)
    t0 = span[0]
    t1 = span[1]
    if d != zero:
        ta = (zero - o) / d
        tb = (wp.float64(n) - o) / d
        t0 = wp.max(t0, wp.min(ta, tb))
        t1 = wp.min(t1, wp.max(ta, tb))
    elif o < zero or o >= wp.float64(n):
        t1 = -wp.float64(1.0)
    return wp.vec2d(t0, t1)


@wp.func
def _axis_walk(i: int, o: wp.float64, d: wp.float64) -> wp.vec3d:
    """Amanatides-Woo set-up of one axis for a ray in cell ``i`` at ``o + t d``.

    Returns (step, t of the next boundary, t between boundaries) with step +-1; an axis the
    ray does not move along never has a boundary ahead (``_FAR``).
    """
    zero = wp.float64(0.0)
    step = wp.float64(1.0)
    if d < zero:
        step = wp.float64(-1.0)
    t_next = wp.float64(_FAR)
    t_delta = wp.float64(_FAR)
    if d != zero:
        t_next = (wp.float64(i) + wp.max(step, zero) - o) / d
        t_delta = wp.abs(wp.float64(1.0) / d)
    return wp.vec3d(step, t_next, t_delta)


@wp.func
def _missed(code: int) -> int:
    """An occupancy code after one miss (a never-observed cell starts at log-odds 0)."""
    start = code
    if code == 0:
        start = CODE_ZERO
    return wp.max(start + CODE_MISS, CODE_MIN)


@wp.func
def _code_label(occupancy: int, roi: int) -> int:
    """The label of probabilistic codes, as :func:`vpp.world.belief.labels_from_codes`."""
    label = wp.int32(0)
    if occupancy != 0:
        label = 1
        if occupancy > CODE_ZERO:
            label = 2
            if roi > CODE_ZERO:
                label = 3
    return label


def _make_kernel(mode: str, atomic: bool):
    """The traversal kernel, specialised (at compile time) for what it does to each cell.

    ``mode``: ``"cast"`` stops each ray at its first solid cell of a packed world;
    ``"mark"`` does that and sets the known flag of every cell it visits; ``"miss"`` walks
    a probabilistic belief's occupancy codes to the end of each segment and applies one
    OctoMap miss per cell and scan (cells flagged with ``SCAN_FLAG`` are skipped: the
    scan's hit cells, and cells an earlier ray of the scan already passed). Specialising
    keeps the inner loop short: none of these choices is evaluated per cell.
    """
    mark = mode == "mark"
    miss = mode == "miss"

    @wp.kernel(module="unique")
    def cast(
        words: wp.array2d(dtype=wp.int32),
        cells: wp.array2d(dtype=wp.uint8),
        roi_codes: wp.array2d(dtype=wp.uint8),
        world_index: wp.array1d(dtype=wp.int32),
        origins: wp.array2d(dtype=wp.float64),
        dirs: wp.array3d(dtype=wp.float64),
        t_begin: wp.array2d(dtype=wp.float64),
        t_end: wp.array2d(dtype=wp.float64),
        nx: int,
        ny: int,
        nz: int,
        out_t: wp.array2d(dtype=wp.float64),
        out_label: wp.array2d(dtype=wp.int32),
        counts: wp.array2d(dtype=wp.int32),
    ):
        b, r = wp.tid()
        g = world_index[b]
        ox = origins[b, 0]
        oy = origins[b, 1]
        oz = origins[b, 2]
        dx = dirs[b, r, 0]
        dy = dirs[b, r, 1]
        dz = dirs[b, r, 2]
        far = wp.float64(_FAR)
        out_t[b, r] = far
        out_label[b, r] = 0

        # Slab test: the part [t0, t1) of the segment [t_begin, t_end) inside the grid box (cell units).
        span = wp.vec2d(t_begin[b, r], t_end[b, r])
        span = _clip_to_slab(span, ox, dx, nx)
        span = _clip_to_slab(span, oy, dy, ny)
        span = _clip_to_slab(span, oz, dz, nz)
        t0 = span[0]
        t1 = span[1]
        if not (t0 < t1):
            return

        ix = wp.clamp(int(wp.floor(ox + t0 * dx)), 0, nx - 1)
        iy = wp.clamp(int(wp.floor(oy + t0 * dy)), 0, ny - 1)
        iz = wp.clamp(int(wp.floor(oz + t0 * dz)), 0, nz - 1)
        wx = _axis_walk(ix, ox, dx)
        wy = _axis_walk(iy, oy, dy)
        wz = _axis_walk(iz, oz, dz)
        sx = int(wx[0])
        sy = int(wy[0])
        sz = int(wz[0])
        tnx = wx[1]
        tny = wy[1]
        tnz = wz[1]
        tdx = wx[2]
        tdy = wy[2]
        tdz = wz[2]

        # The flat index moves by a fixed stride per axis step.
        flat = (ix * ny + iy) * nz + iz
        stride_x = sx * ny * nz
        stride_y = sy * nz
        t = t0
        # Newly known cells of this ray, 16 bits per label (a ray crosses < 65536 cells),
        # added to the environment's counts once at the end: one atomic per ray.
        tally = wp.int64(0)
        while True:
            value = int(cells[g, flat])
            label = value & LABEL_MASK
            if wp.static(miss):  # noqa: SIM102 (alone, so Warp drops the branch at compile time)
                if value < SCAN_FLAG:
                    roi_code = int(roi_codes[g, flat]) & 127
                    after = _missed(value)
                    applied = wp.int32(1)
                    if wp.static(atomic):
                        # Compare-and-swap the byte inside its 32-bit word until this ray
                        # wins, or another ray of the scan has passed the cell first.
                        shift = (flat & 3) * 8
                        applied = wp.int32(0)
                        while True:
                            old_word = words[g, flat >> 2]
                            current = (old_word >> shift) & 255
                            if current >= SCAN_FLAG:
                                break
                            value = current
                            after = _missed(current)
                            new_word = old_word ^ ((current ^ (after | SCAN_FLAG)) << shift)
                            if wp.atomic_cas(words, g, flat >> 2, old_word, new_word) == old_word:
                                applied = 1
                                break
                    else:
                        cells[g, flat] = wp.uint8(after | SCAN_FLAG)
                    if applied != 0:
                        new_label = _code_label(after, roi_code)
                        if new_label != _code_label(value, roi_code):
                            tally += wp.int64(1) << wp.int64(16 * new_label)
            if wp.static(mark):  # noqa: SIM102 (alone, so Warp drops the branch at compile time)
                if value < KNOWN_BIT:
                    if wp.static(atomic):
                        # Rays of one environment run in parallel: the old flag says who won.
                        shift = (flat & 3) * 8
                        old = wp.atomic_or(words, g, flat >> 2, KNOWN_BIT << shift)
                        if ((old >> shift) & KNOWN_BIT) == 0:
                            tally += wp.int64(1) << wp.int64(16 * label)
                    else:
                        # One thread per environment (the CPU path): a plain store.
                        cells[g, flat] = wp.uint8(value | KNOWN_BIT)
                        tally += wp.int64(1) << wp.int64(16 * label)
            if wp.static(not miss):  # noqa: SIM102 (alone, so Warp drops the branch at compile time)
                if label >= 2:
                    out_t[b, r] = t
                    out_label[b, r] = label
                    break
            # Step to the next cell across the nearest boundary (lowest axis on ties).
            if tnx <= tny and tnx <= tnz:
                t = tnx
                ix += sx
                flat += stride_x
                tnx += tdx
                if ix < 0 or ix >= nx:
                    break
            elif tny <= tnz:
                t = tny
                iy += sy
                flat += stride_y
                tny += tdy
                if iy < 0 or iy >= ny:
                    break
            else:
                t = tnz
                iz += sz
                flat += sz
                tnz += tdz
                if iz < 0 or iz >= nz:
                    break
            if not (t < t1):
                break
        if wp.static(mark or miss):  # noqa: SIM102 (alone, so Warp drops the branch at compile time)
            if tally != wp.int64(0):
                for code in range(1, 4):
                    n = int((tally >> wp.int64(16 * code)) & wp.int64(0xFFFF))
                    if n > 0:
                        wp.atomic_add(counts, b, code, n)

    return cast


_KERNELS = {(mode, atomic): _make_kernel(mode, atomic) for mode in ("cast", "mark", "miss") for atomic in (False, True)}


def _make_histogram_kernel(codes: bool):
    """The segment-histogram kernel, specialised for how a cell's label is read.

    ``codes``: the cells are a probabilistic belief's occupancy codes, with ROI codes
    beside them (label as :func:`_code_label`); otherwise a packed ideal world (label
    where the known flag is set, else unknown). The walk is :func:`_make_kernel`'s, from
    ``t = 0`` to ``t_max`` and never stopping; each cell passed adds one to
    ``out[b, r, segment, label]``, the segment being that of the midpoint of the ray's
    interval inside the cell (in metres, ``floor(mid / seg_len)``, clamped).
    """

    @wp.kernel(module="unique")
    def histogram(
        cells: wp.array2d(dtype=wp.uint8),
        roi_codes: wp.array2d(dtype=wp.uint8),
        origins: wp.array2d(dtype=wp.float64),
        dirs: wp.array3d(dtype=wp.float64),
        t_max: wp.float64,
        res: wp.float64,
        seg_len: wp.float64,
        segments: int,
        nx: int,
        ny: int,
        nz: int,
        out: wp.array4d(dtype=wp.int32),
    ):
        b, r = wp.tid()
        ox = origins[b, 0]
        oy = origins[b, 1]
        oz = origins[b, 2]
        dx = dirs[b, r, 0]
        dy = dirs[b, r, 1]
        dz = dirs[b, r, 2]
        zero = wp.float64(0.0)
        half = wp.float64(0.5)

        span = wp.vec2d(zero, t_max)
        span = _clip_to_slab(span, ox, dx, nx)
        span = _clip_to_slab(span, oy, dy, ny)
        span = _clip_to_slab(span, oz, dz, nz)
        t0 = span[0]
        t1 = span[1]
        if not (t0 < t1):
            return

        ix = wp.clamp(int(wp.floor(ox + t0 * dx)), 0, nx - 1)
        iy = wp.clamp(int(wp.floor(oy + t0 * dy)), 0, ny - 1)
        iz = wp.clamp(int(wp.floor(oz + t0 * dz)), 0, nz - 1)
        wx = _axis_walk(ix, ox, dx)
        wy = _axis_walk(iy, oy, dy)
        wz = _axis_walk(iz, oz, dz)
        sx = int(wx[0])
        sy = int(wy[0])
        sz = int(wz[0])
        tnx = wx[1]
        tny = wy[1]
        tnz = wz[1]
        tdx = wx[2]
        tdy = wy[2]
        tdz = wz[2]

        flat = (ix * ny + iy) * nz + iz
        stride_x = sx * ny * nz
        stride_y = sy * nz
        t = t0
        while True:
            # The ray leaves this cell at the nearest boundary, or ends inside it.
            t_exit = wp.min(wp.min(tnx, wp.min(tny, tnz)), t1)
            mid = half * (t * res + t_exit * res)
            seg = wp.clamp(int(wp.floor(mid / seg_len)), 0, segments - 1)
            value = int(cells[b, flat])
            label = wp.int32(0)
            if wp.static(codes):  # specialised at compile time
                label = _code_label(value, int(roi_codes[b, flat]))
            if wp.static(not codes):  # noqa: SIM102 (alone, so Warp drops the branch at compile time)
                if value >= KNOWN_BIT:
                    label = value & LABEL_MASK
            out[b, r, seg, label] = out[b, r, seg, label] + 1
            # Step to the next cell across the nearest boundary (lowest axis on ties).
            if tnx <= tny and tnx <= tnz:
                t = tnx
                ix += sx
                flat += stride_x
                tnx += tdx
                if ix < 0 or ix >= nx:
                    break
            elif tny <= tnz:
                t = tny
                iy += sy
                flat += stride_y
                tny += tdy
                if iy < 0 or iy >= ny:
                    break
            else:
                t = tnz
                iz += sz
                flat += sz
                tnz += tdz
                if iz < 0 or iz >= nz:
                    break
            if not (t < t1):
                break

    return histogram


_HISTOGRAM_KERNELS = {codes: _make_histogram_kernel(codes) for codes in (False, True)}


@dataclass
class CastResult:
    """What :func:`cast_rays` returns.

    Attributes:
        distance: ``(B, R)`` float64, metres along the ray to the entry of the cell where it
            stopped on an occupied or ROI cell; ``inf`` where it stopped on nothing.
        label: ``(B, R)`` uint8 label of that cell, 0 (unknown) where none.
        new_counts: ``(B, 4)`` int64 cells whose known flag this call set, by label code
            (all zeros unless ``mark``).
    """

    distance: torch.Tensor
    label: torch.Tensor
    new_counts: torch.Tensor


def _num_workers() -> int:
    return max(1, min(os.cpu_count() or 1, torch.get_num_threads()))


def _executor() -> ThreadPoolExecutor:
    global _pool
    if _pool is None:
        _pool = ThreadPoolExecutor(max_workers=_num_workers(), thread_name_prefix="vpp-raycast")
    return _pool


def _launch(kernel, B: int, R: int, device: torch.device, inputs) -> None:
    """Run ``kernel`` over ``(B, R)``; ``inputs(lo, hi)`` gives the arguments for envs ``lo:hi``.

    On CUDA: one launch on torch's current stream. On the CPU, Warp runs a launch on one
    thread, so whole environments are split into chunks launched from a thread pool (Warp
    releases the GIL while a CPU kernel runs); no two chunks touch the same environment.
    """
    if device.type == "cuda":
        stream = wp.stream_from_torch(torch.cuda.current_stream(device))
        wp.launch(kernel, dim=(B, R), inputs=inputs(0, B), device=str(device), stream=stream)
        return
    workers = min(_num_workers(), B)
    bounds = [round(i * B / workers) for i in range(workers + 1)]

    def chunk(i: int) -> None:
        lo, hi = bounds[i], bounds[i + 1]
        wp.launch(kernel, dim=(hi - lo, R), inputs=inputs(lo, hi), device="cpu")

    if workers == 1:
        chunk(0)
    else:
        list(_executor().map(chunk, range(workers)))


def _traverse(
    kernel,
    cells: torch.Tensor,
    roi_codes: torch.Tensor,
    world_index: torch.Tensor,
    geometry: GridGeometry,
    origins: torch.Tensor,
    directions: torch.Tensor,
    start: torch.Tensor | None,
    length: float | torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Run a traversal kernel over rays in metres; returns its ``(t, label, counts)`` outputs.

    Converts origins and segment bounds to the kernel's cell units (float64), allocates the
    outputs and launches on the rays' device. ``t`` is in cells, ``_FAR`` where no stop.
    """
    device = directions.device
    B, R, _ = directions.shape
    res = geometry.resolution
    grid_origin = torch.tensor(geometry.origin, dtype=torch.float64, device=device)
    o = ((origins.to(torch.float64) - grid_origin) / res).contiguous()
    d = directions.to(torch.float64).contiguous()
    idx = world_index.to(device=device, dtype=torch.int32).contiguous()
    t_end = (torch.as_tensor(length, dtype=torch.float64, device=device) / res).expand(B, R).contiguous()
    if start is None:
        t_begin = torch.zeros(B, R, dtype=torch.float64, device=device)
    else:
        t_begin = (start.to(device=device, dtype=torch.float64) / res).expand(B, R).contiguous()
    out_t = torch.empty(B, R, dtype=torch.float64, device=device)
    out_label = torch.empty(B, R, dtype=torch.int32, device=device)
    counts = torch.zeros(B, 4, dtype=torch.int32, device=device)
    words = cells.view(torch.int32)
    nx, ny, nz = geometry.shape
    _launch(
        kernel,
        B,
        R,
        device,
        lambda lo, hi: [
            wp.from_torch(words),
            wp.from_torch(cells),
            wp.from_torch(roi_codes),
            wp.from_torch(idx[lo:hi]),
            wp.from_torch(o[lo:hi]),
            wp.from_torch(d[lo:hi]),
            wp.from_torch(t_begin[lo:hi]),
            wp.from_torch(t_end[lo:hi]),
            nx,
            ny,
            nz,
            wp.from_torch(out_t[lo:hi]),
            wp.from_torch(out_label[lo:hi]),
            wp.from_torch(counts[lo:hi]),
        ],
    )
    return out_t, out_label, counts


def cast_rays(
    world: torch.Tensor,
    geometry: GridGeometry,
    origins: torch.Tensor,
    directions: torch.Tensor,
    max_range: float | torch.Tensor,
    *,
    start: torch.Tensor | None = None,
    world_index: torch.Tensor | None = None,
    mark: bool = False,
    atomic: bool | None = None,
) -> CastResult:
    """Cast ``R`` rays from each of ``B`` origins through packed worlds.

    Args:
        world: ``(G, N)`` uint8 packed worlds (see the module docstring), contiguous, on
            the device the rays are on; ``N`` is a multiple of 4 and covers the grid.
        geometry: the grid the worlds live on.
        origins: ``(B, 3)`` ray origins in metres.
        directions: ``(B, R, 3)`` unit ray directions.
        max_range: where each ray ends, metres from its origin: a number or ``(B, R)``.
        start: ``(B, R)`` where each ray starts, metres from its origin (default 0); cells
            before it are neither tested nor marked (e.g. empty space before a region).
        world_index: ``(B,)`` which world each environment reads (default ``arange(B)``).
        mark: set the known flag of every visited cell and count the new ones.
        atomic: mark with atomic OR (rays of one environment in parallel threads, as on
            CUDA) or with plain stores (one thread per environment, as on the CPU).
            Default: atomic on CUDA only. Forcing it on the CPU tests the CUDA logic.

    Returns:
        A :class:`CastResult`.
    """
    _ensure_warp()
    device = directions.device
    B = directions.shape[0]
    if world.dtype != torch.uint8 or world.dim() != 2 or world.shape[1] % 4 or not world.is_contiguous():
        raise ValueError("world must be a contiguous (G, N) uint8 tensor with N a multiple of 4")
    if world.shape[1] < geometry.num_cells:
        raise ValueError(f"world holds {world.shape[1]} cells, the grid needs {geometry.num_cells}")
    if world.device != device:
        raise ValueError(f"world is on {world.device} but the rays are on {device}")
    if world_index is None:
        world_index = torch.arange(B, device=device)
    use_atomics = device.type == "cuda" if atomic is None else atomic
    if mark and device.type != "cuda" and world_index.numel() != torch.unique(world_index).numel():
        # CPU chunks run in parallel threads and Warp's CPU atomics are not thread-safe.
        raise ValueError("mark=True needs a world row per environment (world_index must be unique)")
    kernel = _KERNELS[("mark", bool(use_atomics)) if mark else ("cast", False)]
    # The ROI-code argument is read in "miss" mode only; any uint8 array fills the slot.
    out_t, out_label, counts = _traverse(
        kernel, world, world[:1, :4], world_index, geometry, origins, directions, start, max_range
    )
    distance = torch.where(out_t >= _FAR, torch.full_like(out_t, float("inf")), out_t * geometry.resolution)
    return CastResult(distance=distance, label=out_label.to(torch.uint8), new_counts=counts.to(torch.int64))


def apply_misses(
    occupancy: torch.Tensor,
    roi: torch.Tensor,
    geometry: GridGeometry,
    origins: torch.Tensor,
    directions: torch.Tensor,
    length: torch.Tensor,
    *,
    atomic: bool | None = None,
) -> torch.Tensor:
    """One OctoMap miss for every cell the segments pass, once per cell (the scan's pass).

    Args:
        occupancy: a probabilistic belief's ``(B, N)`` occupancy code tensor, ``N`` a multiple
            of 4. Cells whose occupancy byte has ``SCAN_FLAG`` set are skipped; every cell
            this call updates gets the flag, so the caller clears it after the scan.
        roi: the belief's ``(B, N)`` ROI code tensor, the same shape.
        geometry: the grid.
        origins: ``(B, 3)`` segment origins in metres.
        directions: ``(B, R, 3)`` unit directions.
        length: ``(B, R)`` segment lengths in metres: cells entered before it are passed.
        atomic: as in :func:`cast_rays` (default: on CUDA only).

    Returns:
        ``(B, 4)`` int64 counts of cells whose label changed, by new label.
    """
    _ensure_warp()
    device = directions.device
    B = directions.shape[0]
    for name, codes in (("occupancy", occupancy), ("roi", roi)):
        if codes.dtype != torch.uint8 or codes.shape[0] != B or codes.shape[1] % 4 or not codes.is_contiguous():
            raise ValueError(f"{name} must be a contiguous (B, N) uint8 tensor with N a multiple of 4")
    use_atomics = device.type == "cuda" if atomic is None else atomic
    env = torch.arange(B, device=device)
    _, _, counts = _traverse(
        _KERNELS[("miss", bool(use_atomics))], occupancy, roi, env, geometry, origins, directions, None, length
    )
    return counts.to(torch.int64)


def segment_histogram(
    cells: torch.Tensor,
    geometry: GridGeometry,
    origins: torch.Tensor,
    directions: torch.Tensor,
    max_distance: float,
    segments: int,
    *,
    roi_codes: torch.Tensor | None = None,
) -> torch.Tensor:
    """Count the belief labels of the cells each ray passes, per distance segment.

    Each ray walks exactly from its origin to ``max_distance`` (the part inside the grid),
    through solid cells too. ``[0, max_distance)`` is cut into ``segments`` equal
    segments; a cell passed counts once, under its label, in the segment holding the
    midpoint of the ray's interval inside it (a cell straddling two segments goes to one).

    Args:
        cells: ``(B, N)`` uint8, contiguous, ``N`` covering the grid: a packed ideal world
            (label where the known flag is set, unknown elsewhere) or, with ``roi_codes``,
            a probabilistic belief's occupancy codes.
        geometry: the grid.
        origins: ``(B, 3)`` ray origins in metres.
        directions: ``(B, R, 3)`` unit directions.
        max_distance: where every ray ends, metres (> 0).
        segments: number of distance segments ``D`` (>= 1).
        roi_codes: ``(B, N)`` uint8 ROI codes beside probabilistic ``cells``.

    Returns:
        ``(B, R, D, 4)`` int32 cell counts by segment and label code (0 unknown, 1 free,
        2 occupied, 3 ROI); all zero where a segment lies outside the grid.
    """
    _ensure_warp()
    device = directions.device
    B, R, _ = directions.shape
    if not (max_distance > 0 and segments >= 1):
        raise ValueError(f"segment_histogram needs max_distance > 0 and segments >= 1, got {max_distance}, {segments}")
    named = [("cells", cells)] + ([] if roi_codes is None else [("roi_codes", roi_codes)])
    for name, codes in named:
        if codes.dtype != torch.uint8 or codes.dim() != 2 or codes.shape[0] != B or not codes.is_contiguous():
            raise ValueError(f"{name} must be a contiguous (B, N) uint8 tensor, one row per environment")
        if codes.shape[1] < geometry.num_cells:
            raise ValueError(f"{name} holds {codes.shape[1]} cells, the grid needs {geometry.num_cells}")
        if codes.device != device:
            raise ValueError(f"{name} is on {codes.device} but the rays are on {device}")
    res = geometry.resolution
    grid_origin = torch.tensor(geometry.origin, dtype=torch.float64, device=device)
    o = ((origins.to(device=device, dtype=torch.float64) - grid_origin) / res).contiguous()
    d = directions.to(torch.float64).contiguous()
    roi = cells[:, :4] if roi_codes is None else roi_codes  # read with codes only; any uint8 array fills the slot
    out = torch.zeros(B, R, segments, 4, dtype=torch.int32, device=device)
    # The same float64 numbers as the torch reference, so both bin every cell alike.
    t_max = float(max_distance) / res
    seg_len = float(max_distance) / int(segments)
    nx, ny, nz = geometry.shape
    _launch(
        _HISTOGRAM_KERNELS[roi_codes is not None],
        B,
        R,
        device,
        lambda lo, hi: [
            wp.from_torch(cells[lo:hi]),
            wp.from_torch(roi[lo:hi]),
            wp.from_torch(o[lo:hi]),
            wp.from_torch(d[lo:hi]),
            t_max,
            res,
            seg_len,
            int(segments),
            nx,
            ny,
            nz,
            wp.from_torch(out[lo:hi]),
        ],
    )
    return out


def pack_labels(labels: torch.Tensor) -> torch.Tensor:
    """``(G, X, Y, Z)`` uint8 label grids as ``(G, N)`` packed worlds (no cell known).

    ``N`` is the cell count rounded up to whole 32-bit words; the padding is free space
    that no ray reaches.
    """
    flat = labels.reshape(labels.shape[0], -1)
    n = flat.shape[1]
    out = zeros_huge((flat.shape[0], (n + 3) // 4 * 4), torch.uint8, labels.device)
    out[:, :n] = flat
    return out
