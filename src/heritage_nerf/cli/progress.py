"""A terminal progress bar that consumes training events (the trainer itself never prints)."""

from __future__ import annotations

import sys

from tqdm import tqdm

from heritage_nerf.training import events as ev


class ProgressBar:
    """Shows percent of the schedule, step, stage, loss, PSNR and time left."""

    def __init__(self, file=sys.stderr):
        self.bar = None
        self.file = file

    def __call__(self, event) -> None:
        if isinstance(event, ev.Started):
            what = f"{event.num_images} images, {event.resolution}^3 grid, {event.device}"
            if event.budget_seconds:
                what += f", budget {event.budget_seconds / 60:.1f} min"
            self.bar = tqdm(total=100, unit="%", file=self.file, desc="train", dynamic_ncols=True,
                            bar_format="{desc} {percentage:3.0f}%|{bar}| {postfix}")
            self.bar.write(f"training: {what}")
        elif isinstance(event, ev.Progress) and self.bar is not None:
            self.bar.n = int(100 * event.fraction)
            eta = "?" if event.eta != event.eta else f"{int(event.eta) // 60}:{int(event.eta) % 60:02d}"
            self.bar.set_postfix_str(f"step {event.step} stage {event.stage} loss {event.loss:.4f} "
                                     f"psnr {event.psnr:.2f} left {eta}", refresh=True)
        elif isinstance(event, ev.StageChanged) and self.bar is not None:
            self.bar.write(f"stage {event.stage} at step {event.step}: {event.description}")
        elif isinstance(event, ev.HeldOut) and self.bar is not None:
            cont = "" if event.continuous is None else f"continuous {event.continuous:.2f} dB, "
            self.bar.write(f"held out after stage {event.stage} (step {event.step}, {event.views} views): "
                           f"{cont}binary {event.binary:.2f} dB ({event.seconds:.0f} s, not training time)")
        elif isinstance(event, ev.PatchChosen) and self.bar is not None:
            self.bar.write(f"texels: {event.patch}x{event.patch} per quad (set by {event.limit}; quads "
                           f"{event.side_px:.1f} px wide in the photos, ~{event.quads} seen, "
                           f"asset ~{event.asset_mb:.1f} MB)")
        elif isinstance(event, ev.ModelKept) and self.bar is not None:
            self.bar.write(f"the last stage lost on the held-out views ({event.last_psnr:.2f} dB against "
                           f"{event.kept_psnr:.2f} when it began): the model as it began is kept")
        elif isinstance(event, ev.Finished) and self.bar is not None:
            if not event.interrupted:
                self.bar.n = 100
            self.bar.refresh()
            self.bar.close()
