"""heritage-nerf: posed photos -> hash-coded feature texture mesh -> real-time browser asset.

Public API (what the CLI and a server drive):

- :func:`heritage_nerf.capture.process_images` / ``process_video`` / ``process_rgbd`` -- a posed
  scene directory from a capture (with a progress callback).
- :func:`heritage_nerf.data.load_scene` -- read a scene directory into a :class:`Scene`.
- :func:`heritage_nerf.training.train` -- train with an event sink.
- :func:`heritage_nerf.eval.run_eval.evaluate_run` -- PSNR / SSIM / LPIPS of a run.
- :func:`heritage_nerf.bake.bake_run` -- bake a run into a browser asset.
- :func:`heritage_nerf.render.render_asset` / ``evaluate_asset`` and
  :func:`heritage_nerf.render.video.render_path_video` -- reference renders, scores and videos.
- :func:`heritage_nerf.viewer.serve` -- the web viewer on an asset.
"""

import os as _os

# OpenMP threads that spin while waiting turn a busy machine into a crawl: with another process
# on the cores, each of torch's and our kernels' barriers can cost a whole time slice (measured
# here: 100 training steps took 16 s with passive waiting and over 300 s without). This must be
# set before torch loads libgomp, hence here; the user's own setting wins.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# pycolmap must not be the first to load zlib: Pillow's PNG writer then corrupts the heap
# (see heritage_nerf.capture.sfm); importing zlib first makes every entry point safe.
import zlib as _zlib  # noqa: E402,F401

__version__ = "0.1.0"
