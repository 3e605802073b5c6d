"""The scenes of the paper-tables protocol: three local regions of the shared 7-Scenes kitchen.

The method's own evaluation uses ScanNet RGB-D scenes, 10 images of a local region each, 3 held
out. Our stand-in is ``../shared/datasets/7scenes_redkitchen_tsdf_fusion`` (every 10th frame of a
7-Scenes sequence, 640x480, sensor depth and poses). A region is 10 consecutive shared frames
(90 source frames, about 3 s of the sequence); within it positions 2, 5 and 8 are held out
(interpolated views) and the other 7 train. Each region becomes three scene folders, all of
the same pixels (area-downscaled by the same loader):

- ``sensor/``: ``hnerf process --rgbd`` on the region's frames alone (sensor poses, dense depth,
  normalised to the region);
- ``sfm/``: ``hnerf process --images`` on the region's 10 colour images alone (COLMAP poses and
  SfM sparse depth; no sensor data at all);
- ``ns/``: the sensor scene for nerfstudio, images pre-downscaled with intrinsics divided, and
  ``train/val/test_filenames`` (nerfstudio takes val = test here).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("HNERF_SHARED", REPO.parent / "shared")) / "datasets"
SOURCE = SHARED / "7scenes_redkitchen_tsdf_fusion" / "data"

# Start index (into the sorted shared frames) of each region: chosen where the camera turns
# little (max angle between view axes 12, 7 and 12 degrees) so 7 views constrain the 3 others.
REGIONS = {"kitchen-a": 0, "kitchen-b": 20, "kitchen-c": 50}
TEST_POSITIONS = (2, 5, 8)
REGION_LEN = 10


class RegionError(RuntimeError):
    """A region's scene could not be built (the message says which step failed)."""


def region_frames(name: str, source: Path = SOURCE) -> list[str]:
    """Stems (``frame-000200``) of the region's 10 frames."""
    stems = sorted(p.name[: -len(".color.jpg")] for p in source.glob("frame-*.color.jpg"))
    start = REGIONS[name]
    if len(stems) < start + REGION_LEN:
        raise RegionError(f"{source} has {len(stems)} frames; region {name} needs {start + REGION_LEN}")
    return stems[start : start + REGION_LEN]


def split_of(stems: list[str]) -> tuple[list[str], list[str]]:
    """``(train stems, test stems)`` of a region."""
    test = [stems[i] for i in TEST_POSITIONS]
    return [s for s in stems if s not in test], test


def _frame_key(path: str) -> str:
    m = re.search(r"frame-\d+", path)
    if not m:
        raise RegionError(f"cannot tell which frame {path!r} is")
    return m.group(0)


def add_split(scene_dir: Path, train: list[str], test: list[str]) -> None:
    """Write ``train/val/test_filenames`` into ``scene_dir/transforms.json`` by frame stem."""
    path = scene_dir / "transforms.json"
    data = json.loads(path.read_text())
    by_key = {_frame_key(fr["file_path"]): fr["file_path"] for fr in data["frames"]}
    missing = [s for s in train + test if s not in by_key]
    if missing:
        raise RegionError(f"{path}: frames {missing} were not registered (SfM dropped them)")
    data["train_filenames"] = [by_key[s] for s in train]
    data["test_filenames"] = data["val_filenames"] = [by_key[s] for s in test]
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(path)


def _hnerf(args: list[str], log: Path) -> None:
    cmd = [str(REPO / ".venv" / "bin" / "hnerf"), "process", *args, "--quiet"]
    with open(log, "w") as f:
        res = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT)
    if res.returncode != 0:
        tail = log.read_text().strip().splitlines()[-3:]
        raise RegionError(f"`hnerf process {' '.join(args[:2])}` failed: {' / '.join(tail)}")


def _links(folder: Path, files: list[Path]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for f in files:
        link = folder / f.name
        if not link.exists():
            link.symlink_to(f.resolve())
    return folder


def _build(name: str, root: Path, folder: str, inputs: list[Path], args: list[str], source: Path) -> Path:
    """``root/name/folder``: the region's ``inputs`` linked into a folder of their own, then
    ``hnerf process ARGS`` on it and the region's split added (cached once transforms.json exists)."""
    out = root / name / folder
    if (out / "transforms.json").is_file():
        return out
    src = _links(root / name / f"{folder}-inputs", inputs)
    _hnerf([args[0], str(src), "--out", str(out), "--kind", "room", *args[1:]], root / name / f"process-{folder}.log")
    add_split(out, *split_of(region_frames(name, source)))
    return out


def build_sensor(name: str, root: Path, source: Path = SOURCE) -> Path:
    """``root/name/sensor``: the region through ``hnerf process --rgbd`` (sensor poses and depth)."""
    stems = region_frames(name, source)
    files = [source / "camera-intrinsics.txt"]
    files += [source / f"{s}.{ext}" for s in stems for ext in ("color.jpg", "depth.png", "pose.txt")]
    return _build(name, root, "sensor", files, ["--rgbd"], source)


def build_sfm(name: str, root: Path, source: Path = SOURCE) -> Path:
    """``root/name/sfm``: COLMAP on the region's colour images alone (``hnerf process --images``)."""
    photos = [source / f"{s}.color.jpg" for s in region_frames(name, source)]
    return _build(name, root, "sfm", photos, ["--images", "--camera-sharing", "single"], source)


def build_nerfstudio(sensor: Path, downscale: int) -> Path:
    """``sensor/../ns``: the sensor scene with the images our loader sees at ``downscale``."""
    import numpy as np
    from PIL import Image

    from heritage_nerf.data import load_scene

    out = sensor.parent / "ns"
    if (out / "transforms.json").is_file():
        return out
    src = json.loads((sensor / "transforms.json").read_text())
    scene = load_scene(sensor, "all", downscale)
    (out / "images").mkdir(parents=True, exist_ok=True)
    by_key = {_frame_key(fr["file_path"]): fr for fr in src["frames"]}
    frames = []
    for i, stem in enumerate(scene.names):
        key = _frame_key(stem)
        img = (scene.images[i].clamp(0, 1).numpy() * 255.0 + 0.5).astype(np.uint8)
        Image.fromarray(img).save(out / "images" / f"{key}.png")
        frames.append({"file_path": f"images/{key}.png", "transform_matrix": by_key[key]["transform_matrix"]})
    h, w = scene.images.shape[1:3]
    k = src["fl_x"] / downscale, src["fl_y"] / downscale, src["cx"] / downscale, src["cy"] / downscale
    data = {"camera_model": "OPENCV", "fl_x": k[0], "fl_y": k[1], "cx": k[2], "cy": k[3], "w": w, "h": h,
            "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0, "frames": frames}
    for split in ("train", "val", "test"):
        data[f"{split}_filenames"] = [f"images/{_frame_key(p)}.png" for p in src[f"{split}_filenames"]]
    (out / "transforms.json").write_text(json.dumps(data, indent=1))
    return out
