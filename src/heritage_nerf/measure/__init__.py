"""Measuring on scenes and baked assets: metric scale, lengths and angles, the evidence map."""

from heritage_nerf.measure.scale import (
    UNSCALED,
    Scale,
    ScaleError,
    read_scale,
    scale_from_cameras,
    scale_from_lengths,
    scale_from_points,
    write_scale,
)

__all__ = ["UNSCALED", "Scale", "ScaleError", "read_scale", "scale_from_cameras", "scale_from_lengths",
           "scale_from_points", "write_scale"]
