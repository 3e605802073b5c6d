"""Baking: from a trained run to a real-time asset (see docs/asset-format.md).

:func:`bake_run` is the entry point; bake/bundle.py is the only module here that writes files.
"""

from heritage_nerf.bake.bundle import BakeError, BakeReport, bake_run
from heritage_nerf.bake.manifest import FORMAT, VERSION, AssetError

__all__ = ["bake_run", "BakeReport", "BakeError", "AssetError", "FORMAT", "VERSION"]
