"""Capture: photos, a video or RGB-D frames -> a scene directory for ``hnerf train``.

Library API (the CLI ``hnerf process`` and a server call these)::

    from heritage_nerf.capture import CaptureOptions, CaptureError, process_images
    report = process_images("photos/", "scenes/temple", CaptureOptions(max_size=1600),
                            progress=lambda step, done, total: ...)

See ``docs/capture.md`` for the scene layout and the normalisation convention.
"""

import zlib  # noqa: F401, I001  (before pycolmap: it exports zlib symbols that break Pillow's PNG writer)

from PIL import Image  # noqa: F401

from heritage_nerf.capture.options import CaptureError, CaptureOptions
from heritage_nerf.capture.pipeline import process_images, process_rgbd, process_video
from heritage_nerf.capture.report import CaptureReport

__all__ = ["CaptureError", "CaptureOptions", "CaptureReport", "process_images", "process_rgbd", "process_video"]
