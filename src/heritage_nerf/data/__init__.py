"""Scene parsers: one per format, each returning a :class:`Scene`."""

from heritage_nerf.data.loader import detect_format, load_scene
from heritage_nerf.data.scene import Scene, SceneError

__all__ = ["Scene", "SceneError", "detect_format", "load_scene"]
