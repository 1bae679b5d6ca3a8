"""vpp: learned next-best-view planning for agricultural robots, on TorchRL.

The package is layered (see ``DESIGN.md``): ``world`` <- ``scene`` <- ``sensor`` <- ...;
a module imports only from the layers below it, and nothing below the entry points
imports Hydra.
"""

__version__ = "0.1.0"
