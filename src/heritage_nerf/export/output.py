"""The one place exports touch the disk: a file or a directory tree, written atomically.

A directory is filled as ``OUT.tmp-XXXXXX`` next to the target and renamed into place at the end,
so an export is complete or absent; a single file goes through :func:`heritage_nerf.files.write_atomic`.
An existing target is refused unless ``force`` (a non-empty directory is then replaced whole).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path, PurePosixPath

from heritage_nerf.export.source import ExportError
from heritage_nerf.files import write_atomic


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _check_relative(name: str) -> None:
    p = PurePosixPath(name)
    if not name or p.is_absolute() or any(part in ("", ".", "..") for part in p.parts) or "\\" in name:
        raise ExportError(f"bad export file name {name!r} (relative POSIX paths only)")


def write_file(path, data: bytes, force: bool = False) -> Path:
    """Write one export file (``.glb``) atomically; refuses an existing file unless ``force``."""
    path = Path(path)
    if path.is_dir():
        raise ExportError(f"{path} is a directory; give a file name such as model.glb")
    if path.exists() and not force:
        raise ExportError(f"{path} exists; remove it or pass --force")
    try:
        out = write_atomic(path, data)
        os.chmod(out, 0o644 & ~_umask())
    except OSError as e:
        raise ExportError(f"cannot write {path}: {e.strerror}") from None
    return out


def write_tree(out_dir, files: dict[str, bytes], force: bool = False) -> Path:
    """Write ``files`` (``{relative POSIX path: bytes}``) as the directory ``out_dir``, complete or
    absent. Refuses a non-empty ``out_dir`` unless ``force``, which replaces it. Returns the path."""
    out = Path(out_dir)
    for name in files:
        _check_relative(name)
    if out.exists() and not out.is_dir():
        raise ExportError(f"{out} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise ExportError(f"{out} exists and is not empty; remove it or pass --force")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f"{out.name}.tmp-", dir=out.parent))
    except OSError as e:
        raise ExportError(f"cannot write {out}: {e.strerror}") from None
    mask = _umask()
    try:
        for name, blob in sorted(files.items()):
            os.chmod(write_atomic(tmp / name, blob), 0o644 & ~mask)
        for d in sorted({p for p in tmp.rglob("*") if p.is_dir()} | {tmp}):
            os.chmod(d, 0o755 & ~mask)  # mkdtemp makes a private directory; an export is shared
        if out.is_dir():
            old = out.with_name(f"{out.name}.old-{os.getpid()}")
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise ExportError(f"cannot write {out}: {e.strerror}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
