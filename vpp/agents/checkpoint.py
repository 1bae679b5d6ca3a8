"""Checkpoints written atomically: a killed run never leaves a half-written file.

The state goes to a temporary file in the same folder, is flushed to disk, and then
replaces the checkpoint with ``os.replace`` (atomic on POSIX and Windows), so the last
complete checkpoint survives a kill at any moment.
"""

from __future__ import annotations

import os
import random
import tempfile
from pathlib import Path

import numpy as np
import torch

__all__ = ["checkpoint_info", "load_checkpoint", "save_checkpoint"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def save_checkpoint(path: str | Path, agent, frames: int, save_buffer: bool = False, wall_s: float = 0.0) -> Path:
    """Write the agent's state, the frame count, the training wall time so far (seconds,
    over every resumed part) and the RNG states to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {
        "agent": agent.state_dict(),
        "frames": int(frames),
        "wall_s": float(wall_s),
        "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()},
    }
    if save_buffer:
        state["buffer"] = agent.buffer.state_dict()
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it owner-only; a checkpoint is an ordinary file
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _read(path: Path, device: torch.device | str = "cpu") -> dict:
    try:
        state = torch.load(path, map_location=device, weights_only=False)
    except Exception as error:  # a truncated or foreign file
        raise ValueError(f"cannot read checkpoint {path}: {error}") from error
    if not isinstance(state, dict) or "agent" not in state or "frames" not in state:
        raise ValueError(f"{path} is not a vpp checkpoint (no 'agent' and 'frames' entries)")
    return state


def checkpoint_info(path: str | Path) -> dict:
    """``frames``, ``episodes`` and ``wall_s`` (0 where not recorded) of a checkpoint."""
    state = _read(Path(path))
    return {
        "frames": int(state["frames"]),
        "episodes": int(state["agent"].get("episodes", 0)),
        "wall_s": float(state.get("wall_s", 0.0)),
    }


def load_checkpoint(path: str | Path, agent) -> int:
    """Restore ``agent`` and the RNG states from ``path``; returns the saved frame count."""
    path = Path(path)
    state = _read(path, agent.device)
    agent.load_state_dict(state["agent"])
    if "buffer" in state:
        agent.buffer.load_state_dict(state["buffer"])
    rng = state.get("rng", {})
    if "torch" in rng:
        torch.set_rng_state(rng["torch"].cpu())
        np.random.set_state(rng["numpy"])
        random.setstate(rng["python"])
    return int(state["frames"])
