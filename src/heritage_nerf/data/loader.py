"""One entry point for every scene format: :func:`load_scene` detects the format and dispatches."""

from __future__ import annotations

from pathlib import Path

from heritage_nerf.data.blender import load_blender
from heritage_nerf.data.llff import load_llff
from heritage_nerf.data.scene import Scene, SceneError
from heritage_nerf.data.transforms import load_transforms

FORMATS = {
    "blender": "transforms_train.json (NeRF Blender synthetic)",
    "transforms": "transforms.json (instant-ngp / nerfstudio)",
    "llff": "poses_bounds.npy + images[_N]/ (LLFF)",
}
_LOADERS = {"blender": load_blender, "transforms": load_transforms, "llff": load_llff}


def _expected() -> str:
    return "; ".join(FORMATS.values())


def detect_format(path: str | Path) -> str:
    """``"blender"``, ``"transforms"`` or ``"llff"`` for a scene directory (or one of its marker files).

    Checked in this order: ``transforms_train.json`` -> blender, ``transforms.json`` -> transforms,
    ``poses_bounds.npy`` -> llff. Raises :class:`SceneError` saying what was expected otherwise.
    """
    path = Path(path)
    if path.is_file():
        by_name = {"transforms_train.json": "blender", "transforms.json": "transforms", "poses_bounds.npy": "llff"}
        if path.name in by_name:
            return by_name[path.name]
        if path.suffix == ".json":
            return "transforms"
        raise SceneError(f"{path} is not a scene file; expected a scene directory with one of: {_expected()}")
    if not path.exists():
        raise SceneError(f"scene path {path} does not exist; expected a directory with one of: {_expected()}")
    if not path.is_dir():
        raise SceneError(f"scene path {path} is not a directory")
    if (path / "transforms_train.json").is_file():
        return "blender"
    if (path / "transforms.json").is_file():
        return "transforms"
    if (path / "poses_bounds.npy").is_file():
        return "llff"
    raise SceneError(f"no scene found in {path}: expected one of {_expected()}")


def load_scene(path: str | Path, split: str = "train", downscale: int = 1) -> Scene:
    """Load one split of the scene at ``path`` with images area-downscaled ``downscale`` times.

    ``split``: ``"train"``, ``"val"``, ``"test"`` (and ``"all"`` for transforms / LLFF). ``meta``
    always holds ``format``, ``downscale`` (effective factor w.r.t. the original images) and
    ``original_size`` ``[H, W]``. Raises :class:`SceneError` for a missing path, an unknown layout,
    unreadable files or zero images.
    """
    if isinstance(downscale, bool) or int(downscale) != downscale or downscale < 1:
        raise SceneError(f"downscale must be a positive integer, got {downscale!r}")
    path = Path(path)
    fmt = detect_format(path)
    root = path.parent if path.is_file() else path
    try:
        if fmt == "transforms":
            scene = load_transforms(path, split, int(downscale))
        else:
            scene = _LOADERS[fmt](root, split, int(downscale))
    except SceneError:
        raise
    except (TypeError, ValueError, KeyError, IndexError, AttributeError, ZeroDivisionError, OverflowError,
            EOFError) as e:  # a file of the right name whose content has the wrong shape or types
        raise SceneError(f"{path}: its {fmt} files do not parse ({type(e).__name__}: {e}): write them again "
                         "(hnerf process) or check them against the format") from None
    if scene.num_images == 0:
        raise SceneError(f"{path}: split {split!r} yielded zero images")
    return scene
