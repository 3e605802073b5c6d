"""``hnerf bake``: turn a trained run into a real-time asset directory."""

from __future__ import annotations

import sys

from heritage_nerf.cli.main import UsageError


def register(sub) -> None:
    p = sub.add_parser("bake", help="bake a run into a real-time asset",
                       description="Bake a trained run into an asset directory (binary mesh pages, feature PNGs, "
                                   "mlp.json, manifest.json) that the browser viewer renders.")
    p.add_argument("--run", required=True, help="run directory (with a checkpoint)")
    p.add_argument("--out", required=True, help="asset directory to create (must not exist or be empty)")
    p.add_argument("--patch", type=int,
                   help="texels per quad side (default: the one the run's last stage trained with)")
    p.add_argument("--page", type=int, default=4096, help="largest atlas page side in texels (default 4096)")
    p.add_argument("--data", help="scene directory for the training cameras (default: the run's)")
    p.add_argument("--extra-views", type=int,
                   help="cameras on a sphere around object scenes, for their back (default 128; 0 = none)")
    p.add_argument("--min-component", type=int, default=None,
                   help="smallest connected piece of quads kept (default: 8 for bounded objects, 0 for "
                        "scenes traced along whole rays; 0 = keep every piece)")
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    p.add_argument("--force", action="store_true", help="replace an existing non-empty --out")
    p.set_defaults(func=run)


def run(args) -> int:
    from tqdm import tqdm

    from heritage_nerf.bake import BakeError, bake_run
    from heritage_nerf.training import RunError

    if args.patch is not None and args.patch < 2:
        raise UsageError("--patch must be at least 2")
    if args.page < 2:
        raise UsageError("--page must be at least 2")
    if args.extra_views is not None and args.extra_views < 0:
        raise UsageError("--extra-views must be 0 or more")
    if args.min_component is not None and args.min_component < 0:
        raise UsageError("--min-component must be 0 or more")
    bars: dict = {}

    def progress(phase, done, total):
        bar = bars.get(phase)
        if bar is None:
            unit = {"visibility": "ray", "textures": "quad"}.get(phase, "file")
            bar = bars[phase] = tqdm(total=total, desc=phase, unit=unit, file=sys.stderr, leave=False,
                                     disable=None)
        bar.update(done - bar.n)

    try:
        rep = bake_run(args.run, args.out, patch=args.patch, page=args.page, progress=progress,
                       data=args.data, extra_views=args.extra_views, device=args.device, force=args.force,
                       **({} if args.min_component is None else {"min_component": args.min_component}))
    except (BakeError, RunError) as e:
        raise UsageError(str(e))
    finally:
        for bar in bars.values():
            bar.close()
    _write_views(args, rep.out)
    _write_weak_regions(args, rep.out)
    c = rep.counts
    for note in rep.notes:
        print(f"note: {note}", file=sys.stderr)
    print(f"baked {args.run} -> {rep.out}")
    print(f"quads: {c['candidates']} candidates, {c['hit']} hit, {c['first_opaque']} first opaque, "
          f"{c['kept']} kept ({c['pruned_unseen']} only in extra views' pieces, {c['pruned_small']} in "
          f"{c['pruned_small_components']} pieces under {c['min_component']} quads pruned"
          + (f"; {c['sky']} of the sky" if c.get("sky") else "") + ")")
    print(f"rays: {c['rays']} of {c['rays_full']} sub-pixels ({c['views']} views incl. {c['extra_views']} extra; "
          f"lattice stride {c['stride']['min']}-{c['stride']['max']}, median {c['stride']['median']})")
    sizes = ", ".join(f"{k} {v / 1e6:.2f}" for k, v in rep.bytes.items())
    print(f"pages: {rep.pages}; files (MB): {sizes}")
    print(f"total {rep.total_mb:.2f} MB in {rep.seconds:.1f} s "
          f"({', '.join(f'{k} {v:.1f} s' for k, v in rep.timings.items())})")
    return 0


def _write_views(args, out) -> None:
    """The scene's cameras beside the asset (views.json): the viewer opens at the first photo's."""
    from heritage_nerf.capture.views import write_views
    from heritage_nerf.data import SceneError
    from heritage_nerf.training import read_run

    try:
        info = read_run(args.run)
        write_views(out, args.data or info.data, info.downscale, kind=info.kind)
    except (SceneError, OSError, ValueError) as e:
        print(f"note: no views.json (the viewer frames the whole asset instead): {e}", file=sys.stderr)


def _write_weak_regions(args, out) -> None:
    """The weakly seen regions beside the asset (weak_regions.json and thumbnails): the viewer's
    "Weakly seen regions" list reads them."""
    from heritage_nerf.data import SceneError
    from heritage_nerf.measure.evidence import EvidenceError
    from heritage_nerf.measure.weak_list import write_weak_regions
    from heritage_nerf.training import read_run

    try:
        info = read_run(args.run)
        doc = write_weak_regions(out, args.data or info.data, info.downscale)
        print(f"weak regions: {doc['count']} ({100 * doc['weak_share']:.1f} % of the quads seen by at most "
              f"{doc['max_views']} photo) in weak_regions.json")
    except (EvidenceError, SceneError, OSError, ValueError) as e:
        print(f"note: no weak_regions.json (the viewer lists no weak regions): {e}", file=sys.stderr)
