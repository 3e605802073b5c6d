"""``hnerf render --asset``: render a baked asset at the cameras of a split, one PNG per view.

Called by the ``render`` subcommand (cli/render.py) with its parsed arguments; errors the user
can fix are raised as :class:`~heritage_nerf.bake.manifest.AssetError` (bad asset or options)
or ``SceneError`` (bad scene), which the CLI turns into one line and exit code 2.
"""

from __future__ import annotations

import sys
from pathlib import Path


def cli_render_asset(args) -> int:
    """Render ``args.asset`` at the cameras of ``args.split`` of ``args.data`` into ``args.out``.

    Reads ``args.asset``, ``args.out``, and when present ``args.data`` / ``args.downscale``
    (default: the baked run's), ``args.split`` (``test``), ``args.device`` (``auto``),
    ``args.output`` (``rgb`` | ``alpha`` | ``depth``), ``args.depth_scale`` (1000 per world unit).
    Files are named after each view's image (``r_4.png``). Returns 0.
    """
    import numpy as np
    from tqdm import tqdm

    from heritage_nerf.bake.manifest import AssetError
    from heritage_nerf.data import load_scene
    from heritage_nerf.files import png_bytes, to_uint8, write_atomic
    from heritage_nerf.models.views import scene_camera
    from heritage_nerf.render.asset import load_asset
    from heritage_nerf.render.evaluate import asset_scene_args
    from heritage_nerf.render.reference import render_asset
    from heritage_nerf.training.run import RunError, resolve_device

    output = getattr(args, "output", None) or "rgb"
    if output not in ("rgb", "alpha", "depth"):
        raise AssetError(f"--output {output}: a baked asset renders rgb, alpha or depth")
    if getattr(args, "model", "binary") not in (None, "binary"):
        raise AssetError("a baked asset is the binary model: --model continuous needs --run")
    try:
        device = resolve_device(getattr(args, "device", None) or "auto")
    except RunError as e:
        raise AssetError(str(e)) from None
    asset = load_asset(args.asset, device)
    data, ds = asset_scene_args(asset, getattr(args, "data", None), getattr(args, "downscale", None))
    scene = load_scene(data, getattr(args, "split", None) or "test", ds)
    out = Path(args.out)
    scale = float(getattr(args, "depth_scale", None) or 1000.0)
    for i in tqdm(range(scene.num_images), desc="render", unit="view", file=sys.stderr, disable=None):
        r = render_asset(asset, scene_camera(scene, i))
        if output == "rgb":
            img = to_uint8(r["rgb"].clamp(0, 1))
        elif output == "alpha":
            img = to_uint8(r["acc"].clamp(0, 1))
        else:
            img = np.clip(np.round(r["depth"].numpy() * scale), 0, 65535).astype(np.uint16)
        write_atomic(out / f"{scene.names[i]}.png", png_bytes(img))
    print(f"wrote {scene.num_images} {output} images of {args.asset} to {out}")
    return 0
