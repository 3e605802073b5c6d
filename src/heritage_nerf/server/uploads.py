"""Uploads: stream to a staging folder, check everything, then keep all of it or nothing.

What is kept: images Pillow decodes completely (a truncated JPEG is refused), videos PyAV decodes
a frame of, and zips -- of photos (each entry becomes an image upload), of a posed scene (a
``transforms*.json`` at its top: kept as one ``scene`` upload once :func:`load_scene` reads it) or
of an RGB-D capture (7-Scenes or ScanNet layout: one ``rgbd`` upload).
A zip entry with ``..``, an absolute path or a link, or a compression ratio above the limit, is
refused. Files are stored as ``projects/<project id>/uploads/<upload id>.<ext>``: the client's file
name is kept only as a label.
"""

from __future__ import annotations

import os
import shutil
import stat
import zipfile
from pathlib import Path, PurePosixPath

from heritage_nerf.server.config import Limits
from heritage_nerf.server.storage import new_id

CHUNK = 1 << 20
IMAGE_EXT = {"JPEG": ".jpg", "PNG": ".png", "WEBP": ".webp", "TIFF": ".tif", "BMP": ".bmp", "MPO": ".jpg"}
SCENE_SUFFIXES = {".json", ".npy", ".npz", ".txt"}
"""Files of a posed scene kept besides its images: transforms, depth maps (.npy), the sparse depth
`hnerf process` writes (.npz, read without pickles), RGB-D intrinsics and poses (.txt)."""
SKIP_PARTS = ("__MACOSX",)


class UploadError(Exception):
    """An upload refused; ``status`` 413 (too big / too many) or 422 (unusable), nothing stored."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status, self.message = status, message


def _label(name: str | None) -> str:
    """The client's file name, for display only (never a path)."""
    base = PurePosixPath((name or "file").replace("\\", "/")).name
    return "".join(c for c in base if c.isprintable())[:200] or "file"


def save_stream(src, dst: Path, limits: Limits, label: str) -> int:
    """Copy the file object ``src`` to ``dst`` in chunks, refusing past ``max_file_bytes``."""
    n = 0
    with open(dst, "wb") as f:
        while chunk := src.read(CHUNK):
            n += len(chunk)
            if n > limits.max_file_bytes:
                raise UploadError(413, f"{label} is larger than the limit of {limits.max_file_bytes} bytes: "
                                       "send a smaller file (or raise --max-file-mb)")
            f.write(chunk)
        f.flush()
        os.fsync(f.fileno())
    if n == 0:
        raise UploadError(422, f"{label} is empty: send the photo, video or zip itself")
    return n


def check_image(path: Path, limits: Limits, label: str) -> dict | None:
    """``{"format", "width", "height"}`` of a fully decodable image, None when not an image."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            w, h = im.size
            if w * h > limits.max_pixels:
                raise UploadError(413, f"{label} has {w}x{h} pixels, more than the limit of {limits.max_pixels}: "
                                       "downscale it before uploading")
            fmt = im.format
            im.load()  # decodes every pixel: a truncated file fails here
    except UploadError:
        raise
    except Image.DecompressionBombError:
        raise UploadError(413, f"{label} has more pixels than the limit of {limits.max_pixels}: "
                               "downscale it before uploading") from None
    except UnidentifiedImageError:
        return None
    except (OSError, ValueError, SyntaxError) as e:
        if fmt_guess(path):
            raise UploadError(422, f"{label} is a damaged image ({e}): copy it again from the camera or phone")
        return None
    if fmt not in IMAGE_EXT:
        raise UploadError(422, f"{label} is a {fmt} image: send JPEG, PNG, WebP, TIFF or BMP")
    return {"format": fmt, "width": w, "height": h}


def fmt_guess(path: Path) -> bool:
    """Whether the file starts like a JPEG or PNG (so a decode failure means damage, not another type)."""
    with open(path, "rb") as f:
        head = f.read(8)
    return head.startswith(b"\xff\xd8") or head.startswith(b"\x89PNG")


def check_video(path: Path, label: str) -> dict | None:
    """``{"width", "height", "frames", "seconds"}`` of a video with a decodable frame, else None."""
    import av

    try:
        with av.open(str(path)) as c:
            if not c.streams.video:
                return None
            s = c.streams.video[0]
            for frame in c.decode(s):
                seconds = float(s.duration * s.time_base) if s.duration else None
                return {"width": frame.width, "height": frame.height, "frames": s.frames or None, "seconds": seconds}
    except (av.error.FFmpegError, OSError, ValueError, UnicodeDecodeError):
        return None
    return None


def _zip_members(zf: zipfile.ZipFile, limits: Limits, label: str) -> list[zipfile.ZipInfo]:
    members, total = [], 0
    for info in zf.infolist():
        name = info.filename
        parts = PurePosixPath(name.replace("\\", "/")).parts
        if name.startswith(("/", "\\")) or ".." in parts or (parts and parts[0].endswith(":")):
            raise UploadError(422, f"{label}: entry {name!r} points outside the zip: make the zip from the "
                                   "folder itself, with relative paths")
        mode = info.external_attr >> 16
        if stat.S_ISLNK(mode):
            raise UploadError(422, f"{label}: entry {name!r} is a link: zip the files themselves")
        if info.is_dir() or any(p in SKIP_PARTS or p.startswith(".") for p in parts):
            continue
        if info.file_size > limits.max_file_bytes:
            raise UploadError(413, f"{label}: entry {name!r} is larger than the limit of {limits.max_file_bytes} bytes")
        if info.compress_size and info.file_size / info.compress_size > limits.max_zip_ratio:
            raise UploadError(413, f"{label}: entry {name!r} expands {info.file_size / info.compress_size:.0f}x "
                                   "(a zip bomb?): send the photos zipped normally")
        total += info.file_size
        if total > limits.max_zip_bytes:
            raise UploadError(413, f"{label} expands past the limit of {limits.max_zip_bytes} bytes")
        members.append(info)
    if len(members) > limits.max_files:
        raise UploadError(413, f"{label} holds {len(members)} files, more than the limit of {limits.max_files}")
    if not members:
        raise UploadError(422, f"{label} is an empty zip: put the photos (or a posed scene) in it")
    return members


def _extract(zf: zipfile.ZipFile, info: zipfile.ZipInfo, dst: Path, limits: Limits) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    n = 0
    with zf.open(info) as src, open(dst, "wb") as f:
        while chunk := src.read(CHUNK):
            n += len(chunk)
            if n > info.file_size or n > limits.max_file_bytes:  # a lying header
                raise UploadError(413, f"zip entry {info.filename!r} is larger than it says")
            f.write(chunk)


class Staging:
    """Files of one upload request, checked in a private folder before they are kept."""

    def __init__(self, uploads_dir: Path, limits: Limits):
        self.final = uploads_dir
        self.dir = uploads_dir / f".staging-{new_id()}"
        self.dir.mkdir(parents=True)
        self.limits = limits
        self.rows: list[dict] = []  # each: id, kind, name, staged path, bytes, info

    def add(self, fileobj, filename: str | None) -> None:
        label = _label(filename)
        if len(self.rows) >= self.limits.max_files:
            raise UploadError(413, f"more than {self.limits.max_files} files in one upload: send them in batches")
        tmp = self.dir / f"in-{len(self.rows)}-{new_id()}"
        n = save_stream(fileobj, tmp, self.limits, label)
        self.add_file(tmp, label, n)

    def add_received(self, tmp: Path, label: str, n: int) -> None:
        """A file already written into the staging folder (streamed from the request)."""
        if n == 0:
            raise UploadError(422, f"{label} is empty: send the photo, video or zip itself")
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        self.add_file(tmp, label, n)

    def add_file(self, tmp: Path, label: str, n: int) -> None:
        if (info := check_image(tmp, self.limits, label)) is not None:
            self._keep(tmp, "image", label, n, info, IMAGE_EXT[info["format"]])
        elif zipfile.is_zipfile(tmp):
            self._add_zip(tmp, label)
        elif (info := check_video(tmp, label)) is not None:
            self._keep(tmp, "video", label, n, info, Path(label).suffix.lower()[:6] or ".mp4")
        else:
            raise UploadError(422, f"{label} is neither an image, a video nor a zip that can be decoded: "
                                   "send JPEG/PNG photos, one video (MP4, MOV, ...) or a zip of photos")

    def _keep(self, tmp: Path, kind: str, label: str, n: int, info: dict, ext: str) -> None:
        if not ext.startswith(".") or not ext[1:].isalnum():
            ext = ".bin"
        uid = new_id()
        self.rows.append({"id": uid, "kind": kind, "name": label, "staged": tmp, "bytes": n, "info": info,
                          "ext": ext})

    def _add_zip(self, tmp: Path, label: str) -> None:
        try:
            zf = zipfile.ZipFile(tmp)
        except zipfile.BadZipFile:
            raise UploadError(422, f"{label} is a damaged zip: zip the folder again") from None
        with zf:
            members = _zip_members(zf, self.limits, label)
            names = [PurePosixPath(m.filename).parts for m in members]
            root = names[0][:-1] if names and all(len(p) > 1 and p[0] == names[0][0] for p in names) else ()
            depth = len(root[:1])
            scene = any(len(p) == depth + 1 and p[-1].startswith("transforms") and p[-1].endswith(".json")
                        or p[-1] == "poses_bounds.npy" for p in names)
            rgbd = any(p[-1].endswith(".depth.png") for p in names) or {"color", "depth", "pose"} <= {
                p[depth] for p in names if len(p) > depth + 1}
            if scene or rgbd:
                self._add_folder(zf, members, label, depth, "scene" if scene else "rgbd")
                return
            for m in members:
                dst = self.dir / f"z-{new_id()}"
                _extract(zf, m, dst, self.limits)
                sub = f"{label}/{m.filename}"
                info = check_image(dst, self.limits, sub)
                if info is None:
                    raise UploadError(422, f"{sub} is not an image: a zip of photos holds only photos "
                                           "(or a posed scene with its transforms.json)")
                self._keep(dst, "image", _label(m.filename), m.file_size, info, IMAGE_EXT[info["format"]])
        tmp.unlink()

    def _add_folder(self, zf: zipfile.ZipFile, members: list, label: str, depth: int, kind: str) -> None:
        """A posed scene or an RGB-D capture, kept as one folder: images and the small text / JSON
        / NumPy files that pose them; anything else (a readme) is dropped."""
        from heritage_nerf.data import SceneError, load_scene

        out = self.dir / f"{kind}-{new_id()}"
        total = 0
        skipped = []
        for m in members:
            rel = PurePosixPath(*PurePosixPath(m.filename).parts[depth:])
            dst = out / rel
            _extract(zf, m, dst, self.limits)
            total += m.file_size
            if rel.suffix.lower() not in SCENE_SUFFIXES and check_image(dst, self.limits, f"{label}/{rel}") is None:
                dst.unlink()  # a readme or the like: not part of the scene, not kept
                skipped.append(str(rel))
        if kind == "rgbd":
            n = sum(1 for p in out.rglob("*.png") if "depth" in p.name or p.parent.name == "depth")
            if n == 0:
                raise UploadError(422, f"{label} has no depth images: zip a 7-Scenes or ScanNet RGB-D capture")
            self._keep(out, "rgbd", label, total, {"depth_frames": n, "skipped": skipped}, ".rgbd")
            return
        try:
            scene = load_scene(out, "train", 1)
        except (SceneError, OSError, ValueError, KeyError) as e:
            raise UploadError(422, f"{label} holds a transforms.json that does not load ({e}): zip a scene "
                                   "written by hnerf process, or upload the photos instead") from None
        info = {"images": int(scene.num_images), "width": int(scene.width), "height": int(scene.height),
                "skipped": skipped}
        self._keep(out, "scene", label, total, info, ".scene")

    def commit(self, store, pid: str, data_dir: Path) -> list[dict]:
        """Move every checked file into place and record them in one transaction."""
        if not self.rows:
            raise UploadError(422, "no files in the upload: send them in the multipart field 'files'")
        moved, rows = [], []
        try:
            for r in self.rows:
                final = self.final / (r["id"] + (r["ext"] if r["kind"] not in ("scene", "rgbd") else ""))
                os.replace(r["staged"], final)
                moved.append(final)
                rows.append({**r, "path": str(final.relative_to(data_dir))})
            return store.add_uploads(pid, rows)
        except BaseException:
            for p in moved:
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
            raise

    def cleanup(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)
