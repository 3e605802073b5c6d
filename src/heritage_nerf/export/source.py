"""Reading the baked asset that an export starts from (docs/asset-format.md)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


class ExportError(ValueError):
    """An asset cannot be exported as asked; the message says what to fix."""


@dataclass
class AssetFiles:
    """A baked asset in memory: its checked manifest and the bytes of every file it lists."""

    root: Path
    manifest: dict
    files: dict[str, bytes]
    """``{file name: bytes}``: ``manifest.json``, the MLP file, each page's OBJ and two PNGs and,
    when the manifest has one, each page's evidence map."""

    @property
    def mlp_name(self) -> str:
        mlp = self.manifest.get("mlp")
        return mlp.get("file", "mlp.json") if isinstance(mlp, dict) else "mlp.json"


def _plain(name) -> bool:
    return isinstance(name, str) and bool(name) and "/" not in name and "\\" not in name \
        and not name.startswith(".") and "\0" not in name


def read_asset(asset_dir) -> AssetFiles:
    """Load the manifest of ``asset_dir`` and the files it lists (only those: stray files in the
    directory are not exported). Raises :class:`ExportError` naming what is missing or wrong."""
    from heritage_nerf.bake.manifest import MANIFEST, AssetError, page_file_names, read_manifest

    root = Path(asset_dir)
    if not root.is_dir():
        raise ExportError(f"{root} is not a directory (give the directory written by hnerf bake)")
    try:
        man = read_manifest(root)
    except AssetError as e:
        raise ExportError(str(e)) from None
    out = AssetFiles(root, man, {})
    names = [MANIFEST, out.mlp_name] + [n for p in man["pages"] for n in page_file_names(p)]
    names += list((man.get("evidence") or {}).get("pages", []))  # the evidence map, for the viewer's overlay
    for name in names:
        if not _plain(name):
            raise ExportError(f"{root}/manifest.json names the file {name!r}, which is not a plain file name")
        try:
            out.files[name] = (root / name).read_bytes()
        except OSError as e:
            raise ExportError(f"{root}: cannot read {name}, which the manifest lists ({e.strerror}); "
                              "bake the asset again") from None
    return out
