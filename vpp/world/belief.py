"""The batched belief map: what B cameras have learnt about their worlds so far.

Two update modes (pick with ``mode``):

``"ideal"`` (the paper's simulation)
    A cell a ray passes or hits takes its true label. The map keeps one byte per cell and
    environment: the true label in bits 0-1 and a *known* flag in bit 7 (the packed world
    layout that :mod:`vpp.sensor.kernels` casts rays through), so the belief of a cell is
    its true label once known and ``UNKNOWN`` before.

``"probabilistic"`` (OctoMap semantics, for depth data and the arm environment)
    Occupancy log-odds per cell, hit +0.85, miss -0.4, clamped to [-2.0, 3.5], occupied
    when above 0; a second log-odds for "is ROI" with the same increments, updated at the
    cells where measured points land (ROI points hit, other points miss). Within one scan a
    cell is updated once: a hit wins over a pass (OctoMap's ``computeUpdate``) and a ROI
    hit over a non-ROI hit. Both log-odds are stored as one byte each: the values are
    exact multiples of 0.05, so ``code = logodds / 0.05 + 41`` (1..111) loses nothing, and
    code 0 means the cell was never observed. Two bytes per cell and environment.

Every update returns ``(B, 4)`` counts, indexed by :class:`Label` code, of cells whose
belief label changed to that label (in ``ideal`` mode: newly known cells).

>>> from vpp.world import GridGeometry, Label
>>> geo = GridGeometry((0, 0, 0), 0.1, (4, 4, 4))
>>> belief = BeliefMap(geo, batch_size=2, mode="probabilistic")
>>> env, flat = torch.tensor([0, 0]), torch.tensor([5, 6])
>>> belief.integrate(env, flat, torch.tensor([True, False]), env[:0], flat[:0]).tolist()
[[0, 0, 1, 1], [0, 0, 0, 0]]

Cell 6 became occupied, cell 5 ROI, in environment 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch

from vpp.world.grid import GridGeometry, LabelGrid
from vpp.world.labels import Label
from vpp.world.memory import zeros_huge

#: Packed-world layout (ideal mode): label code in the low two bits, known flag in bit 7.
KNOWN_BIT = 0x80
LABEL_MASK = 0x03

#: OctoMap's default sensor model in log-odds: hit p 0.7, miss p 0.4, clamped to p 0.12..0.97 (docs/paper.md).
LOG_ODDS_HIT = 0.85
LOG_ODDS_MISS = -0.4
LOG_ODDS_MIN = -2.0
LOG_ODDS_MAX = 3.5
_STEP = 0.05  # every constant above is an integer number of these
#: Probabilistic storage: the byte code of log-odds 0 (code 0 is "never observed"), the
#: hit and miss increments in code steps, and the clamping range of the codes.
CODE_ZERO = 41
CODE_HIT = round(LOG_ODDS_HIT / _STEP)
CODE_MISS = round(LOG_ODDS_MISS / _STEP)
CODE_MIN = round(LOG_ODDS_MIN / _STEP) + CODE_ZERO
CODE_MAX = round(LOG_ODDS_MAX / _STEP) + CODE_ZERO
#: Codes use 7 bits; bit 7 of an occupancy byte is a scratch flag that the scan insertion
#: of :mod:`vpp.sensor` sets and clears within one scan (never set between scans).
SCAN_FLAG = 0x80

Mode = Literal["ideal", "probabilistic"]


def log_odds_from_code(code: torch.Tensor) -> torch.Tensor:
    """Log-odds (float32) of stored codes; NaN where the cell was never observed."""
    value = (code.to(torch.float32) - CODE_ZERO) * _STEP
    return torch.where(code == 0, torch.full_like(value, float("nan")), value)


def _padded(n: int) -> int:
    return (n + 3) // 4 * 4  # whole 32-bit words, for the kernels' atomics


@dataclass
class Coverage:
    """Found and total target cells per environment (``(B,)`` int64 each).

    ``roi`` and ``occupied`` give the ratios; an environment with no target cells of a
    class has ratio 0 for it (check the totals to tell that case apart).
    """

    roi_found: torch.Tensor
    roi_total: torch.Tensor
    occupied_found: torch.Tensor
    occupied_total: torch.Tensor

    @property
    def roi(self) -> torch.Tensor:
        """Share of target ROI cells believed ROI, ``(B,)`` float32."""
        return self.roi_found / self.roi_total.clamp(min=1)

    @property
    def occupied(self) -> torch.Tensor:
        """Share of target occupied cells believed occupied or ROI, ``(B,)`` float32."""
        return self.occupied_found / self.occupied_total.clamp(min=1)


@dataclass
class CoverageTargets:
    """The cells coverage is measured on, per environment, as ``-1``-padded flat indices.

    Built once per scene (``from_ground_truth``), so that measuring coverage each step is
    a gather of a few thousand cells, not a pass over the whole grid.
    """

    roi: torch.Tensor
    occupied: torch.Tensor

    @classmethod
    def from_ground_truth(cls, ground_truth: torch.Tensor, observable: torch.Tensor | None = None) -> CoverageTargets:
        """Targets from ``(B, X, Y, Z)`` true labels, optionally only where ``observable``."""
        gt = ground_truth.reshape(ground_truth.shape[0], -1)
        keep = torch.ones_like(gt, dtype=torch.bool) if observable is None else observable.reshape(gt.shape)
        return cls(
            roi=_padded_indices(keep & (gt == Label.ROI)), occupied=_padded_indices(keep & (gt == Label.OCCUPIED))
        )


def _padded_indices(mask: torch.Tensor) -> torch.Tensor:
    """Row-wise ``nonzero`` of a ``(B, N)`` mask as a ``(B, K)`` tensor padded with -1."""
    counts = mask.sum(dim=1)
    width = int(counts.max()) if counts.numel() else 0
    out = torch.full((mask.shape[0], width), -1, dtype=torch.long, device=mask.device)
    env, flat = torch.nonzero(mask, as_tuple=True)
    start = torch.cumsum(counts, 0) - counts
    out[env, torch.arange(env.numel(), device=mask.device) - start[env]] = flat
    return out


class BeliefMap:
    """Belief over a grid for a batch of environments, on any torch device.

    Args:
        geometry: the grid.
        batch_size: number of environments ``B``.
        mode: ``"ideal"`` or ``"probabilistic"`` (see the module docstring).
        device: where the map lives.

    In ``ideal`` mode the true labels live inside the map: pass them to :meth:`reset`.

    >>> from vpp.world import GridGeometry
    >>> geo = GridGeometry((0, 0, 0), 0.1, (2, 2, 2))
    >>> belief = BeliefMap(geo, batch_size=1)
    >>> belief.reset(torch.full((1, 2, 2, 2), int(Label.FREE), dtype=torch.uint8))
    >>> belief.mark_observed(torch.tensor([0, 0]), torch.tensor([3, 3])).tolist()  # counted once
    [[0, 1, 0, 0]]
    """

    def __init__(
        self, geometry: GridGeometry, batch_size: int, mode: Mode = "ideal", device: torch.device | str = "cpu"
    ) -> None:
        if mode not in ("ideal", "probabilistic"):
            raise ValueError(f"belief mode must be 'ideal' or 'probabilistic', got {mode!r}")
        if batch_size < 1:
            raise ValueError(f"belief batch_size must be >= 1, got {batch_size!r}")
        self.geometry = geometry
        self.batch_size = int(batch_size)
        self.mode: Mode = mode
        self.device = torch.device(device)
        n = geometry.num_cells
        if mode == "ideal":
            # Until reset() provides the truth, every cell is unknown with label code 0.
            self.world = zeros_huge((batch_size, _padded(n)), torch.uint8, self.device)
        else:
            # Rows padded to whole 32-bit words, for the kernels' compare-and-swap on CUDA.
            self.occupancy = zeros_huge((batch_size, _padded(n)), torch.uint8, self.device)
            self.roi = zeros_huge((batch_size, _padded(n)), torch.uint8, self.device)

    # ------------------------------------------------------------------ state
    @property
    def bytes_per_cell(self) -> int:
        """Bytes of map storage per cell and environment (1 ideal, 2 probabilistic)."""
        return 1 if self.mode == "ideal" else 2

    def _env_rows(self, env_mask: torch.Tensor | None) -> torch.Tensor:
        if env_mask is None:
            return torch.arange(self.batch_size, device=self.device)
        env_mask = env_mask.to(self.device).reshape(-1)
        if env_mask.numel() != self.batch_size:
            raise ValueError(f"env_mask has {env_mask.numel()} entries, the belief has {self.batch_size} environments")
        return torch.nonzero(env_mask).squeeze(-1)

    def reset(self, ground_truth: torch.Tensor | LabelGrid | None = None, env_mask: torch.Tensor | None = None) -> None:
        """Forget everything in the environments of ``env_mask`` (all by default).

        Args:
            ground_truth: ``ideal`` mode only, and required there: the true labels, one
                ``(X, Y, Z)`` grid (or :class:`LabelGrid`) for all reset environments or
                ``(B_reset, X, Y, Z)``, one per reset environment in order.
            env_mask: boolean ``(B,)``: which environments to reset.
        """
        rows = self._env_rows(env_mask)
        if self.mode == "probabilistic":
            if ground_truth is not None:
                raise ValueError("a probabilistic belief does not hold the ground truth; cast through it instead")
            self.occupancy[rows] = 0
            self.roi[rows] = 0
            return
        if ground_truth is None:
            raise ValueError("an ideal belief needs the ground truth at reset (its cells take their true labels)")
        labels = ground_truth.labels if isinstance(ground_truth, LabelGrid) else ground_truth
        if tuple(labels.shape[-3:]) != self.geometry.shape:
            raise ValueError(
                f"ground truth of shape {tuple(labels.shape)} does not match the grid {self.geometry.shape}"
            )
        if labels.dtype != torch.uint8 or (labels.numel() and int(labels.max()) > int(Label.ROI)):
            raise ValueError("ground truth must be uint8 label codes 0..3")
        labels = labels.to(self.device).reshape(-1, self.geometry.num_cells)
        if labels.shape[0] not in (1, rows.numel()):
            raise ValueError(f"got {labels.shape[0]} ground-truth grids for {rows.numel()} reset environments")
        n = self.geometry.num_cells
        self.world[rows, :n] = labels.expand(rows.numel(), n)
        self.world[rows, n:] = 0

    def rows(self, index: torch.Tensor) -> BeliefMap:
        """A new belief holding a copy of the environments ``index`` (1-D, in order).

        With :meth:`set_rows` this updates a subset of environments (e.g. the first view
        after a partial reset) with functions that work on whole beliefs.
        """
        index = index.to(self.device).reshape(-1)
        out = BeliefMap.__new__(BeliefMap)
        out.geometry, out.batch_size, out.mode, out.device = self.geometry, int(index.numel()), self.mode, self.device
        for name in self._storage_names():
            setattr(out, name, getattr(self, name)[index].contiguous())
        return out

    def set_rows(self, index: torch.Tensor, other: BeliefMap) -> None:
        """Write ``other`` (as made by :meth:`rows`) back into the environments ``index``."""
        if other.mode != self.mode or other.geometry != self.geometry or other.batch_size != index.numel():
            raise ValueError("set_rows needs a belief of the same mode and grid with one row per index")
        index = index.to(self.device).reshape(-1)
        for name in self._storage_names():
            getattr(self, name)[index] = getattr(other, name)

    def _storage_names(self) -> tuple[str, ...]:
        return ("world",) if self.mode == "ideal" else ("occupancy", "roi")

    def labels(self) -> torch.Tensor:
        """Belief labels ``(B, X, Y, Z)`` uint8 (a new tensor)."""
        n = self.geometry.num_cells
        if self.mode == "ideal":
            packed = self.world[:, :n]
            labels = torch.where(packed >= KNOWN_BIT, packed & LABEL_MASK, torch.zeros_like(packed))
        else:
            labels = labels_from_codes(self.occupancy[:, :n], self.roi[:, :n])
        return labels.reshape(self.batch_size, *self.geometry.shape)

    def labels_at(self, flat: torch.Tensor) -> torch.Tensor:
        """Belief labels ``(B, K)`` at per-environment flat indices ``(B, K)`` (-1: unknown)."""
        safe = flat.clamp(min=0)
        if self.mode == "ideal":
            packed = torch.gather(self.world, 1, safe)
            labels = torch.where(packed >= KNOWN_BIT, packed & LABEL_MASK, torch.zeros_like(packed))
        else:
            labels = labels_from_codes(torch.gather(self.occupancy, 1, safe), torch.gather(self.roi, 1, safe))
        return torch.where(flat >= 0, labels, torch.zeros_like(labels))

    def observed_at(self, flat: torch.Tensor) -> torch.Tensor:
        """``ideal`` mode: whether the cells at per-environment flat indices ``(B, K)`` have
        been seen (-1 entries: ``False``). A seen cell holds its true label, so for the
        scene's target cells this is "found", at one gather instead of a label decode."""
        self._require("ideal")
        return (torch.gather(self.world, 1, flat.clamp(min=0)) >= KNOWN_BIT) & (flat >= 0)

    def roi_cells(self, index: int) -> torch.Tensor:
        """Flat indices ``(K,)`` (ascending) of every cell environment ``index`` believes ROI:
        what ``labels()[index] == Label.ROI`` finds, read faster.

        A full label pass decodes every cell (0.22-0.35 s at 8 M cells on 2 CPU cores); an
        ROI cell needs an ROI log-odds above 0 (``ideal``: the ROI label bits), so one
        comparison picks the few candidates and only those are labelled.
        """
        n = self.geometry.num_cells
        if self.mode == "ideal":  # the true label sits in the low bits, known or not
            candidates = _where(self.world[index, :n], lambda row: (row & LABEL_MASK) == int(Label.ROI))
        else:
            candidates = _where(self.roi[index, :n], lambda row: row > CODE_ZERO)
        labels = self.labels_of(torch.full_like(candidates, index), candidates)
        return candidates[labels == Label.ROI]

    def labels_of(self, env: torch.Tensor, flat: torch.Tensor) -> torch.Tensor:
        """Belief labels of the cells ``(env[i], flat[i])`` (any equal shapes; -1: unknown)."""
        safe = flat.clamp(min=0)
        if self.mode == "ideal":
            packed = self.world.view(-1)[env * self.world.shape[1] + safe]
            labels = torch.where(packed >= KNOWN_BIT, packed & LABEL_MASK, torch.zeros_like(packed))
        else:
            keys = env * self.occupancy.shape[1] + safe
            labels = labels_from_codes(self.occupancy.view(-1)[keys], self.roi.view(-1)[keys])
        return torch.where(flat >= 0, labels, torch.zeros_like(labels))

    def known_counts(self) -> torch.Tensor:
        """``(B, 4)`` number of cells with each belief label (a pass over the whole map)."""
        labels = self.labels().reshape(self.batch_size, -1).long()
        return torch.stack([(labels == k).sum(dim=1) for k in range(4)], dim=1)

    def coverage(self, targets: CoverageTargets) -> Coverage:
        """Found ROI and occupied target cells per environment."""
        roi_valid = targets.roi >= 0
        occ_valid = targets.occupied >= 0
        roi_found = (self.labels_at(targets.roi) == Label.ROI) & roi_valid
        occ_found = (self.labels_at(targets.occupied) >= Label.OCCUPIED) & occ_valid
        return Coverage(
            roi_found=roi_found.sum(dim=1),
            roi_total=roi_valid.sum(dim=1),
            occupied_found=occ_found.sum(dim=1),
            occupied_total=occ_valid.sum(dim=1),
        )

    # ---------------------------------------------------------------- updates
    def mark_observed(self, env: torch.Tensor, flat: torch.Tensor) -> torch.Tensor:
        """``ideal`` mode: cells ``(env[i], flat[i])`` take their true label.

        The plain-torch update (the camera's fused kernel does the same inside the ray
        cast). Duplicates are fine: each cell is counted once. Returns ``(B, 4)`` counts
        of newly known cells by label.
        """
        self._require("ideal")
        n_pad = self.world.shape[1]
        keys = torch.unique(env.to(self.device) * n_pad + flat.to(self.device))
        world = self.world.view(-1)
        values = world[keys]
        new = values < KNOWN_BIT
        keys, values = keys[new], values[new]
        world[keys] = values | KNOWN_BIT
        return self._count(keys // n_pad, (values & LABEL_MASK).long())

    def integrate(
        self,
        env_hit: torch.Tensor,
        flat_hit: torch.Tensor,
        hit_is_roi: torch.Tensor,
        env_free: torch.Tensor,
        flat_free: torch.Tensor,
    ) -> torch.Tensor:
        """``probabilistic`` mode: integrate one scan with OctoMap's update rule.

        Args:
            env_hit: cells where measured points landed (endpoints): their env index.
            flat_hit: the same cells' flat index in their world.
            hit_is_roi: whether each endpoint's point was classified ROI.
            env_free: cells the rays passed through before their endpoints: their env index.
            flat_free: the same cells' flat index in their world.

        Returns ``(B, 4)`` counts of cells whose label changed, by their new label.
        """
        self._require("probabilistic")
        if not (env_hit.shape == flat_hit.shape == hit_is_roi.shape and env_free.shape == flat_free.shape):
            raise ValueError(
                f"integrate() needs equal lengths: env_hit {tuple(env_hit.shape)}, flat_hit {tuple(flat_hit.shape)}, "
                f"hit_is_roi {tuple(hit_is_roi.shape)}; "
                f"env_free {tuple(env_free.shape)}, flat_free {tuple(flat_free.shape)}"
            )
        n = self.occupancy.shape[1]  # row length, padding included
        dev = self.device
        hit_keys = env_hit.to(dev) * n + flat_hit.to(dev)
        hit_is_roi = hit_is_roi.to(dev)
        occ_hit = torch.unique(hit_keys)
        free = torch.unique(env_free.to(dev) * n + flat_free.to(dev))
        free = free[~torch.isin(free, occ_hit)]  # a hit wins over a pass in the same scan
        roi_hit = torch.unique(hit_keys[hit_is_roi])
        roi_miss = torch.unique(hit_keys[~hit_is_roi])
        roi_miss = roi_miss[~torch.isin(roi_miss, roi_hit)]  # ROI wins where a scan says both

        touched = torch.cat((occ_hit, free))
        occ, roi = self.occupancy.view(-1), self.roi.view(-1)
        before = labels_from_codes(occ[touched], roi[touched])
        occ[occ_hit] = _updated(occ[occ_hit], CODE_HIT)
        occ[free] = _updated(occ[free], CODE_MISS)
        roi[roi_hit] = _updated(roi[roi_hit], CODE_HIT)
        roi[roi_miss] = _updated(roi[roi_miss], CODE_MISS)
        after = labels_from_codes(occ[touched], roi[touched])
        changed = after != before
        return self._count(touched[changed] // n, after[changed].long())

    def _count(self, env: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
        flat = torch.bincount(env * 4 + label, minlength=self.batch_size * 4)
        return flat.reshape(self.batch_size, 4)

    def _require(self, mode: Mode) -> None:
        if self.mode != mode:
            raise ValueError(f"this operation needs a {mode!r} belief, this one is {self.mode!r}")


def _where(row: torch.Tensor, test) -> torch.Tensor:
    """Indices ``(K,)`` of a 1-D ``row`` where ``test`` holds. On the CPU through numpy:
    its comparison and ``flatnonzero`` take 5 ms at 8 M cells, torch's 25 and 45."""
    if row.device.type == "cpu":
        return torch.from_numpy(np.flatnonzero(test(row.numpy())))
    return torch.nonzero(test(row)).squeeze(-1)


def _updated(code: torch.Tensor, delta: int) -> torch.Tensor:
    """Codes after adding ``delta`` log-odds steps; a never-observed cell starts at 0."""
    value = torch.where(code == 0, torch.full_like(code, CODE_ZERO), code).to(torch.int16) + delta
    return value.clamp(CODE_MIN, CODE_MAX).to(torch.uint8)


def labels_from_codes(occupancy: torch.Tensor, roi: torch.Tensor) -> torch.Tensor:
    """Belief labels of probabilistic occupancy and ROI codes (same shapes, uint8)."""
    occupied = occupancy > CODE_ZERO
    labels = torch.where(occupied, torch.full_like(occupancy, int(Label.OCCUPIED)), torch.full_like(occupancy, 1))
    labels = torch.where(occupied & (roi > CODE_ZERO), torch.full_like(labels, int(Label.ROI)), labels)
    return torch.where(occupancy == 0, torch.zeros_like(labels), labels)
