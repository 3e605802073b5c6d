"""Exports of a baked asset to other formats (docs/export.md).

One module per format, each a function from an asset directory to bytes (or ``{relative path:
bytes}``) that writes nothing: :mod:`.web` (a self-contained static site: viewer, asset, metadata,
annotations), :mod:`.mobilenerf` (a folder the published MobileNeRF web viewers render) and
:mod:`.gltf` (a glTF 2.0 binary with a baked colour texture). :mod:`.output` is the one place that
puts export bytes on disk, atomically; :mod:`.mobilenerf_check` renders a MobileNeRF export with
those viewers' maths (the tests' reference check).
"""

from heritage_nerf.export.source import ExportError, read_asset

__all__ = ["ExportError", "read_asset"]
