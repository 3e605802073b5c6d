"""Preview frames of the live model, rendered by the worker between training steps.

The trainer calls its sink synchronously inside the loop, so a sink that holds the trainer
(handed over by ``train(on_trainer=...)``) can render from the model being trained, between two
steps, with no locking. :class:`LivePreview` does that for the latest request a client sent and
keeps the **train : render ratio** ``r``: at most a share ``1 - r`` of the worker's wall time goes
to rendering. It is a token bucket: every second of training earns ``(1 - r) / r`` seconds of
rendering credit, a render spends its duration, and a request waits while the credit is negative,
i.e. until training has paid for the last render (the first one runs at once). The credit is
capped at one render, so a long quiet spell cannot buy a burst; over time the share of rendering
is at most ``1 - r`` and, with requests back to back, close to it. ``r = 1``: no previews until the
client lowers it. The trainer calls the sink every ``log_every`` steps, so platform jobs log every
few steps (``LOG_EVERY``) to give previews a fine enough grain. The achieved share, over a
decaying 20-second window and over the whole run, is in every event; both are read at the
moments training has paid for the last render (whole train + render cycles), so the figure shown
is the share actually kept, not the peak right after a render.

A request may name a **view** of the scene -- ``{"view": {"split": "train" | "test", "index": i}}``
-- instead of (or beside) a free camera: the preview is then rendered from that photo's exact
camera (its intrinsics, aspect and distortion, scaled to ``width``) and the ``preview`` event
carries the PSNR of the render against the photo at that size (``psnr``; ``held_out`` says whether
the view is one the model never trains on).
"""

from __future__ import annotations

import math
import time

import numpy as np

from heritage_nerf.files import png_bytes, to_uint8

DEFAULT_RATIO = 0.9
"""Share of the worker's time kept for training while a page asks for previews (0.8 before: the
castle job trained at 0.59 of the same job unwatched, 20 % of it spent on previews)."""
LOG_EVERY = 5
"""Training steps between sink calls in platform jobs (the preview grain)."""
MAX_SIDE = 1024
WINDOW_SECONDS = 20.0
"""Time constant of the exponentially decaying window the reported share is measured over."""
OUTPUTS = ("rgb", "depth", "opacity")
MODELS = ("continuous", "binary")
SPLITS = ("train", "test")


class PreviewError(ValueError):
    """A preview request that cannot be rendered; the message says what to send instead."""


def parse_request(msg: dict) -> dict:
    """Check a client's ``{"preview": {...}, "ratio": r}`` message; returns the normalised request
    ``{"c2w": [4][4] row-major, "fov_y", "width", "height", "output", "model", "ratio", "id"}``."""
    p = msg.get("preview")
    if not isinstance(p, dict):
        raise PreviewError('send {"preview": {"c2w": [16 numbers], "fovY": deg, "width": px, '
                           '"output": "rgb"|"depth"|"opacity", "model": "continuous"|"binary"}, "ratio": r}')
    c2w = p.get("c2w")
    if not (isinstance(c2w, list) and len(c2w) == 16 and all(isinstance(x, (int, float)) and math.isfinite(x)
                                                             for x in c2w)):
        raise PreviewError("preview.c2w: give 16 finite numbers (a 4x4 camera-to-world, column-major, OpenGL axes)")
    fov = p.get("fovY", 50.0)
    if not isinstance(fov, (int, float)) or not 1.0 <= fov <= 170.0:
        raise PreviewError("preview.fovY: give the vertical field of view in degrees, 1..170")
    width = p.get("width", 256)
    height = p.get("height", width)
    for name, v in (("width", width), ("height", height)):
        if not isinstance(v, int) or not 8 <= v <= MAX_SIDE:
            raise PreviewError(f"preview.{name}: give a whole number of pixels in 8..{MAX_SIDE}")
    output, model = p.get("output", "rgb"), p.get("model", "continuous")
    if output not in OUTPUTS:
        raise PreviewError(f"preview.output: one of {', '.join(OUTPUTS)}")
    if model not in MODELS:
        raise PreviewError(f"preview.model: one of {', '.join(MODELS)}")
    ratio = msg.get("ratio", DEFAULT_RATIO)
    if not isinstance(ratio, (int, float)) or not 0.0 < ratio <= 1.0:
        raise PreviewError("ratio: the share of time kept for training, a number in (0, 1] (default 0.9)")
    view = p.get("view")
    if view is not None:
        if not (isinstance(view, dict) and view.get("split", "train") in SPLITS and isinstance(view.get("index"), int)
                and not isinstance(view.get("index"), bool) and 0 <= view["index"] < 100_000):
            raise PreviewError('preview.view: give {"split": "train" | "test", "index": a whole number >= 0}')
        view = {"split": view.get("split", "train"), "index": int(view["index"])}
    m = np.asarray(c2w, np.float64).reshape(4, 4).T  # column-major -> row-major
    return {"c2w": m.tolist(), "fov_y": float(fov), "width": width, "height": height, "output": output,
            "model": model, "ratio": float(ratio), "id": msg.get("id"), "view": view}


def request_camera(req: dict):
    """The free camera of a parsed request (pinhole, centred principal point)."""
    import torch

    from heritage_nerf.models.views import Camera

    w, h = req["width"], req["height"]
    fy = 0.5 * h / math.tan(math.radians(req["fov_y"]) / 2)
    return Camera(torch.tensor(req["c2w"], dtype=torch.float32), torch.tensor([fy, fy, w / 2, h / 2]), w, h)


def render_preview(trainer, req: dict, cam=None) -> tuple[np.ndarray, "torch.Tensor | None"]:  # noqa: F821
    """``([H, W, 3]`` uint8 image, the float RGB or None) of the trainer's live model for a parsed
    request, from ``cam`` (default: the request's free camera)."""
    import torch

    from heritage_nerf.models.views import render_view

    cam = cam or request_camera(req)
    model = trainer.coarse if getattr(trainer, "coarse", None) is not None else trainer.model
    binary = req["model"] == "binary"
    out = render_view(model, cam, trainer.background, binary=binary, continuous=not binary)
    suffix = "_binary" if binary else ""
    if req["output"] == "rgb":
        rgb = out["rgb" + suffix].clamp(0, 1)
        return to_uint8(rgb), rgb
    if req["output"] == "opacity":
        img = out["acc" + suffix].clamp(0, 1)
    else:  # depth: near = bright, normalised over the covered pixels
        d, acc = out["depth" + suffix], out["acc" + suffix]
        sel = d[acc > 0.5]
        lo, hi = (float(sel.min()), float(sel.max())) if sel.numel() else (0.0, 1.0)
        img = torch.where(acc > 0.5, 1 - (d - lo) / max(hi - lo, 1e-6), torch.zeros_like(d)).clamp(0, 1)
    return np.repeat(to_uint8(img)[..., None], 3, axis=2), None


class SceneViews:
    """The cameras and photos a request's ``view`` names: the training views from the live trainer
    (at its resolution), the held-out ones loaded from the scene once, on first use."""

    def __init__(self, scene_dir=None, downscale: int = 1):
        self.scene_dir, self.downscale = scene_dir, int(downscale)
        self._test = None

    def _held_out(self):
        if self._test is None:
            from heritage_nerf.data import SceneError, load_scene

            try:
                self._test = load_scene(self.scene_dir, "test", self.downscale) if self.scene_dir else False
            except SceneError:
                self._test = False
        return self._test or None

    def camera_and_photo(self, trainer, view: dict, width: int):
        """``(camera at width px, photo [H, W, 3] at that size)``; PreviewError for no such view."""
        import torch

        from heritage_nerf.models.views import Camera

        if view["split"] == "train":
            n = trainer.images.shape[0]
            i = view["index"]
            if i >= n:
                raise PreviewError(f"preview.view: the training views are 0..{n - 1}")
            h0, w0 = trainer.images.shape[1:3]
            cam = Camera(trainer.c2w[i].cpu(), trainer.intr[i].cpu(), w0, h0,
                         None if trainer.dist is None else trainer.dist[i].cpu())
            photo = trainer.images[i].float().cpu()
        else:
            test = self._held_out()
            n = 0 if test is None else test.num_images
            i = view["index"]
            if i >= n:
                raise PreviewError("preview.view: this scene has no held-out views" if n == 0 else
                                   f"preview.view: the held-out views are 0..{n - 1}")
            from heritage_nerf.models.views import scene_camera

            cam = scene_camera(test, i)
            photo = test.images[i].float()
            h0, w0 = test.height, test.width
        cam = cam.scaled(width / w0)
        small = torch.nn.functional.interpolate(photo.permute(2, 0, 1)[None], size=(cam.height, cam.width),
                                                mode="area")[0].permute(1, 2, 0)
        return cam, small


class LivePreview:
    """Called from the training sink: takes preview requests, renders them within the ratio.

    Args:
        take_request: ``() -> dict | None``, the latest raw client message (from the channel).
        publish: ``publish(event, frame_bytes)``.
    """

    def __init__(self, take_request, publish, scene=None, downscale: int = 1):
        self.take_request = take_request
        self.publish = publish
        self.views = SceneViews(scene, downscale)
        self.trainer = None
        self.pending: dict | None = None
        self.ratio = DEFAULT_RATIO
        self.train_w = self.render_w = 0.0  # decayed seconds in the window
        self.train_total = self.render_total = 0.0
        self.frames = 0
        self.last_render = 0.0  # seconds the last preview took: the estimate of the next one
        self.credit = 0.0  # rendering seconds earned by training (negative: a debt to train off)
        self._last = None
        self._shown = (0.0, 0.0)  # (window share, whole-run share) at the last paid-up moment

    def attach(self, trainer) -> None:
        self.trainer = trainer
        self._last = time.monotonic()

    def _add(self, train: float, render: float) -> None:
        decay = math.exp(-(train + render) / WINDOW_SECONDS)
        self.train_w = self.train_w * decay + train
        self.render_w = self.render_w * decay + render
        self.train_total += train
        self.render_total += render

    def share(self) -> float:
        """Share of recent wall time spent rendering previews."""
        tot = self.train_w + self.render_w
        return self.render_w / tot if tot > 0 else 0.0

    def earn(self, train_seconds: float) -> None:
        """Training time since the last call: rendering credit at the current ratio (capped)."""
        if self.ratio < 1.0:
            cap = max(self.last_render, 0.1)
            self.credit = min(cap, self.credit + train_seconds * (1 - self.ratio) / self.ratio)

    def may_render(self) -> bool:
        return self.pending is not None and self.ratio < 1.0 and self.credit >= 0.0

    def spend(self, render_seconds: float) -> None:
        self.credit -= render_seconds
        self.last_render = render_seconds

    def stats(self) -> dict:
        """The shares as of the last moment training had paid for every render (whole cycles)."""
        return {"render_share": round(self._shown[0], 4), "render_share_total": round(self._shown[1], 4),
                "ratio": self.ratio, "preview_frames": self.frames}

    def _settle(self) -> None:
        if self.credit >= 0.0:
            tot = self.train_total + self.render_total
            self._shown = (self.share(), self.render_total / tot if tot else 0.0)

    def tick(self, step: int) -> None:
        """Between two steps: account the training time since the last call, take a new request,
        render the pending one if the ratio allows."""
        if self.trainer is None:
            return
        now = time.monotonic()
        self._add(now - self._last, 0.0)
        self.earn(now - self._last)
        self._settle()
        raw = self.take_request()
        if raw is not None:
            try:
                self.pending = parse_request(raw)
                self.ratio = self.pending["ratio"]
            except PreviewError as e:
                self.publish({"type": "error", "message": str(e)}, None)
        if self.may_render():
            req, self.pending = self.pending, None
            t0 = time.monotonic()
            extra = {}
            try:
                cam, photo = (None, None) if req["view"] is None else self.views.camera_and_photo(
                    self.trainer, req["view"], req["width"])
            except PreviewError as e:
                self.publish({"type": "error", "message": str(e)}, None)
                self._last = time.monotonic()
                return
            image, rgb = render_preview(self.trainer, req, cam)
            if photo is not None:
                value = None if rgb is None else _psnr(rgb, photo)
                extra = {"view": req["view"], "held_out": req["view"]["split"] == "test",
                         "psnr": None if value is None else round(value, 3)}
            frame = png_bytes(image)
            dt = time.monotonic() - t0
            self._add(0.0, dt)
            self.spend(dt)
            self.frames += 1
            self.publish({"type": "preview", "step": step, "width": int(image.shape[1]), "height": int(image.shape[0]),
                          "output": req["output"], "model": req["model"], "id": req["id"],
                          "render_seconds": round(dt, 4), **extra, **self.stats()}, frame)
        self._last = time.monotonic()


def _psnr(a, b) -> float | None:
    """PSNR (dB) of two [H, W, 3] images in [0, 1]; None when identical (infinite)."""
    mse = float(((a.float() - b.float()) ** 2).mean())
    return None if mse <= 0 else -10.0 * math.log10(mse)
