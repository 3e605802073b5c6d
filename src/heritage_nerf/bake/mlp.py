"""``mlp.json``: the colour MLP the viewer runs per pixel, in the published layout.

Keys ``{i}_weights`` (``[in][out]``, so ``y = x W + b``) and ``{i}_bias`` (``[out]``) for each
layer ``i``, plus ``obj_num`` (number of pages). Input ``x = [f_0 .. f_7, d_x, d_y, d_z]``: the 8
features in [0, 1] (uint8 / 255) and the unit world view direction (camera -> point); ReLU
between layers, sigmoid after the last: ``rgb = sigmoid(MLP(x))``.
"""

from __future__ import annotations

import json


def mlp_layout(colour_mlp) -> dict:
    """The manifest's description of the network: layer widths and activations."""
    layers = [colour_mlp.layers[0].in_features] + [layer.out_features for layer in colour_mlp.layers]
    return {"file": "mlp.json", "layers": layers, "activation": "relu", "output": "sigmoid",
            "input": "features 0..7 (uint8/255), then view direction x, y, z"}


def mlp_dict(colour_mlp, obj_num: int) -> dict:
    """``mlp.json`` content: the export of the model's ColourMLP plus ``obj_num``."""
    d = colour_mlp.export()
    d["obj_num"] = int(obj_num)
    return d


def mlp_bytes(colour_mlp, obj_num: int) -> bytes:
    """``mlp.json`` as bytes (float64 values written with full precision)."""
    return json.dumps(mlp_dict(colour_mlp, obj_num)).encode()
