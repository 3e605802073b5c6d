"""heritage-nerf: posed photos -> hash-coded feature texture mesh -> real-time browser asset.

Public API (what the CLI and a server drive):

- :func:`heritage_nerf.data.load_scene` -- read a scene directory into a :class:`Scene`.
- :func:`heritage_nerf.training.train` -- train with an event sink.
- :func:`heritage_nerf.eval.evaluate_run` -- PSNR / SSIM / LPIPS of a run.
"""

__version__ = "0.1.0"
