"""vpp: learned next-best-view planning for agricultural robots, on TorchRL.

The package is layered, bottom to top ``world`` <- ``scene`` <- ``sensor`` <- ``envs`` <-
``transforms`` <- ``models`` <- ``agents`` <- ``evaluation`` <- ``viz``, then the top-level
modules and the entry points: a module imports only from its own layer and the layers
below it, and nothing below the entry points imports Hydra (the docs' Architecture page,
``docs/architecture.md``).
``vpp.make_env`` builds the transformed environment and ``vpp.make_arm_env`` the
robot-arm one, and ``vpp.load_pretrained`` the policy that ships with vpp (:mod:`vpp.pretrained`);
they are imported on first use, so ``import vpp`` stays light. Importing
vpp registers the gymnasium adapter as ``"vpp/P3D-v0"`` (:mod:`vpp.gym`).
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"
__all__ = ["load_pretrained", "make_arm_env", "make_env"]


def __getattr__(name: str) -> Any:
    if name in ("make_env", "make_arm_env"):
        import vpp.make

        return getattr(vpp.make, name)
    if name == "load_pretrained":
        import vpp.pretrained

        return vpp.pretrained.load_pretrained
    raise AttributeError(f"module 'vpp' has no attribute {name!r}")


def _register_gymnasium() -> None:
    import gymnasium  # light; the adapter itself (torch, torchrl) loads on gymnasium.make

    if "vpp/P3D-v0" not in gymnasium.registry:
        gymnasium.register("vpp/P3D-v0", entry_point="vpp.gym:P3DGymEnv")


_register_gymnasium()
