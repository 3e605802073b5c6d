"""The one in-memory scene type that every parser returns and every consumer reads.

Conventions (fixed here, relied upon everywhere):

- ``c2w`` is camera-to-world in **OpenGL camera axes**: x right, y up, the camera looks along -z.
  This is the convention of Blender / instant-ngp ``transforms.json``. Parsers of other formats
  (LLFF, COLMAP, RGB-D in OpenCV axes) convert into it.
- Pixel (u, v) has its centre at (u + 0.5, v + 0.5); ``cx, cy`` are in the same pixel units
  (the instant-ngp / OpenCV convention).
- Images are float32 RGB in [0, 1], already composited over ``background`` when the source has alpha.
- Distortion is OpenCV's (k1, k2, p1, p2), applied to normalised camera coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch


class SceneError(ValueError):
    """A scene cannot be read; the message says which file and what to do."""


@dataclass
class Scene:
    """Posed images of one split of a scene.

    Attributes:
        images: ``[N, H, W, 3]`` float32 RGB in [0, 1].
        c2w: ``[N, 4, 4]`` float32 camera-to-world, OpenGL axes (see module docstring).
        intrinsics: ``[N, 4]`` float32 ``(fx, fy, cx, cy)`` in pixels of *these* images.
        names: file stem of each image (``"r_4"``), used to name rendered outputs.
        scene_box: ``[2, 3]`` float32 world-space ``(min, max)`` of the region to model.
        background: ``[3]`` float32 RGB composited behind the model, or ``None`` for scenes whose
            background is real geometry (the trainer then uses a random background).
        distortion: ``[N, 4]`` float32 OpenCV ``(k1, k2, p1, p2)``, or ``None`` for pinhole.
        masks: ``[N, H, W]`` float32 in [0, 1] (source alpha), or ``None``.
        depths: ``[N, H, W]`` float32 depth along the camera's -z axis in world units,
            0 where invalid, or ``None``.
        kind: ``"object"`` (360° capture of an object), ``"forward"`` (forward-facing) or
            ``"room"`` (inside a space).
        source: path of the scene directory, for messages and provenance.
        split: which split these images are (``"train"``, ``"test"``, ...).
        meta: free-form provenance (format name, downscale factor, normalisation, ...), JSON-able.
        depth_weights: ``[N, H, W]`` float32 confidence of each pixel of ``depths`` in [0, 1]: 1 where
            a dense (sensor) depth map is valid, the sample's weight where the depth is a sparse SfM
            track point (reprojection error and track length; see ``capture/sparse_depth.py``), 0
            where ``depths`` is 0. ``None`` when ``depths`` is ``None``, or when a parser gives depth
            without weights: then weigh every valid pixel 1.
    """

    images: torch.Tensor
    c2w: torch.Tensor
    intrinsics: torch.Tensor
    names: list[str]
    scene_box: torch.Tensor
    background: torch.Tensor | None = None
    distortion: torch.Tensor | None = None
    masks: torch.Tensor | None = None
    depths: torch.Tensor | None = None
    kind: str = "object"
    source: str = ""
    split: str = "train"
    meta: dict = field(default_factory=dict)
    depth_weights: torch.Tensor | None = None

    def __post_init__(self) -> None:
        n = self.images.shape[0]
        if self.images.ndim != 4 or self.images.shape[-1] != 3:
            raise SceneError(f"images must be [N, H, W, 3], got {tuple(self.images.shape)}")
        if self.c2w.shape != (n, 4, 4):
            raise SceneError(f"c2w must be [{n}, 4, 4], got {tuple(self.c2w.shape)}")
        if self.intrinsics.shape != (n, 4):
            raise SceneError(f"intrinsics must be [{n}, 4], got {tuple(self.intrinsics.shape)}")
        if len(self.names) != n:
            raise SceneError(f"{len(self.names)} names for {n} images")
        if self.scene_box.shape != (2, 3):
            raise SceneError(f"scene_box must be [2, 3], got {tuple(self.scene_box.shape)}")
        for name in ("distortion",):
            v = getattr(self, name)
            if v is not None and v.shape != (n, 4):
                raise SceneError(f"{name} must be [{n}, 4], got {tuple(v.shape)}")
        if self.depth_weights is not None and self.depths is None:
            raise SceneError("depth_weights given without depths")
        for name in ("masks", "depths", "depth_weights"):
            v = getattr(self, name)
            if v is not None and v.shape != self.images.shape[:3]:
                raise SceneError(f"{name} must be {tuple(self.images.shape[:3])}, got {tuple(v.shape)}")

    @property
    def num_images(self) -> int:
        return self.images.shape[0]

    @property
    def height(self) -> int:
        return self.images.shape[1]

    @property
    def width(self) -> int:
        return self.images.shape[2]

    def cube(self) -> tuple[torch.Tensor, float]:
        """The training cube around ``scene_box``: ``(centre [3], half_size)``."""
        centre = 0.5 * (self.scene_box[0] + self.scene_box[1])
        half = float(0.5 * (self.scene_box[1] - self.scene_box[0]).max())
        return centre, half

    def subset(self, idx: list[int]) -> "Scene":
        """The same scene restricted to images ``idx`` (in that order)."""
        t = torch.as_tensor(idx, dtype=torch.long)
        pick = lambda x: None if x is None else x[t]  # noqa: E731
        return Scene(
            images=self.images[t], c2w=self.c2w[t], intrinsics=self.intrinsics[t],
            names=[self.names[i] for i in idx], scene_box=self.scene_box,
            background=self.background, distortion=pick(self.distortion), masks=pick(self.masks),
            depths=pick(self.depths), kind=self.kind, source=self.source, split=self.split,
            meta=dict(self.meta), depth_weights=pick(self.depth_weights),
        )
