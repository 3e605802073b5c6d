"""Reference rendering of baked assets (the ground truth the browser viewer is compared with).

:func:`load_asset` reads an asset directory into tensors, :func:`render_asset` renders it from a
camera with the viewer's math; :func:`cli_render_asset` / :func:`evaluate_asset` back
``hnerf render --asset`` and ``hnerf eval --asset``.
"""

from heritage_nerf.bake.manifest import AssetError
from heritage_nerf.render.asset import Asset, load_asset
from heritage_nerf.render.cli import cli_render_asset
from heritage_nerf.render.evaluate import evaluate_asset
from heritage_nerf.render.reference import render_asset

__all__ = ["Asset", "AssetError", "cli_render_asset", "evaluate_asset", "load_asset", "render_asset"]
