"""``hnerf export``: a baked asset as a MobileNeRF-viewer folder, a glTF binary or a static web
site (docs/export.md). Encodes everything in memory, then writes it atomically."""

from __future__ import annotations

import json
from pathlib import Path

from heritage_nerf.cli.main import UsageError

FORMATS = ("mobilenerf", "glb", "web", "archive")


def register(sub) -> None:
    p = sub.add_parser("export", help="export a baked asset (MobileNeRF viewers, glTF, web site)",
                       description="Export a baked asset: 'mobilenerf' (a folder for the published "
                                   "MobileNeRF web viewers), 'glb' (glTF 2.0 binary with a baked colour "
                                   "texture) or 'web' (a self-contained static site: viewer, asset, "
                                   "metadata, annotations; --out ending in .zip writes a zip) or 'archive' "
                                   "(a BagIt archival package: photos, capture, glb, OBJ, asset, paradata, "
                                   "JSON-LD metadata, annotations, tours; .zip for a zip of it).")
    p.add_argument("asset", metavar="ASSET_DIR", help="directory written by hnerf bake")
    p.add_argument("--format", required=True, choices=FORMATS)
    p.add_argument("--out", required=True, metavar="PATH",
                   help="output folder (mobilenerf, web), .glb file (glb) or .zip (web)")
    p.add_argument("--viewer", default="synthetic", choices=("synthetic", "forwardfacing", "unbounded"),
                   help="mobilenerf: which published viewer to fit (default synthetic)")
    p.add_argument("--up", default="z", help="the world's up axis: z (default), y, x or 'X,Y,Z'")
    p.add_argument("--metadata", metavar="FILE.json", help="glb, web: a JSON object (title, creator, ...)")
    p.add_argument("--annotations", metavar="FILE.json",
                   help="web: a JSON list of {title, text, anchor: [x, y, z], camera?}")
    p.add_argument("--tours", metavar="FILE.json", help="web, archive: a JSON list of guided tours (docs/publish.md)")
    p.add_argument("--base-url", metavar="URL", help="web, archive: where the export will be published "
                                                      "(absolute links in the JSON-LD, IIIF and oEmbed files)")
    p.add_argument("--no-photos", action="store_true", help="archive: list the photos' hashes, do not copy them")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.set_defaults(func=run)


def _up(s: str) -> list[float]:
    axes = {"x": [1.0, 0, 0], "y": [0, 1.0, 0], "z": [0, 0, 1.0]}
    if s in axes:
        return axes[s]
    try:
        v = [float(x) for x in s.split(",")]
    except ValueError:
        v = []
    if len(v) != 3:
        raise UsageError(f"--up {s!r}: give x, y, z or three numbers 'X,Y,Z'")
    return v


def _json_file(path: str | None, what: str, kind: type):
    if path is None:
        return None
    try:
        data = json.loads(Path(path).read_text())
    except OSError as e:
        raise UsageError(f"--{what} {path}: cannot read it ({e.strerror})") from None
    except json.JSONDecodeError as e:
        raise UsageError(f"--{what} {path}: not valid JSON ({e})") from None
    if not isinstance(data, kind):
        raise UsageError(f"--{what} {path}: expected a JSON {'object' if kind is dict else 'list'}")
    return data


def _paradata_json(asset: str, up) -> bytes:
    from heritage_nerf.publish.paradata import paradata_for_asset

    if not (Path(asset) / "manifest.json").is_file():
        return b"null\n"  # the exporter itself says what is wrong with the asset
    return (json.dumps(paradata_for_asset(asset, up=up), indent=2, allow_nan=False) + "\n").encode()


def _write(out: Path, files: dict[str, bytes], force: bool) -> Path:
    """A tree of files as a folder, or as a zip of it when ``out`` ends in .zip."""
    from heritage_nerf.export.output import write_file, write_tree

    if out.suffix.lower() == ".zip":
        from heritage_nerf.publish.export import zip_bytes

        return write_file(out, zip_bytes(files, root=out.stem), force)
    return write_tree(out, files, force)


def run(args) -> int:
    from heritage_nerf.export import ExportError
    from heritage_nerf.export.output import write_file, write_tree
    from heritage_nerf.publish import PublishError

    up = _up(args.up)
    metadata = _json_file(args.metadata, "metadata", dict)
    annotations = _json_file(args.annotations, "annotations", list)
    out = Path(args.out)
    try:
        if args.format == "mobilenerf":
            from heritage_nerf.export.mobilenerf import mobilenerf_files

            files = mobilenerf_files(args.asset, args.viewer, up)
            files["paradata.json"] = _paradata_json(args.asset, up)  # paradata in every export (docs/publish.md)
            written = write_tree(out, files, args.force)
        elif args.format == "glb":
            from heritage_nerf.export.gltf import glb_bytes

            if out.suffix.lower() != ".glb":
                raise UsageError(f"--out {out}: a glb export is one file; name it *.glb")
            meta = {**(metadata or {}), "paradata": json.loads(_paradata_json(args.asset, up))}  # docs/publish.md
            written = write_file(out, glb_bytes(args.asset, meta, up), args.force)
        elif args.format == "archive":
            from heritage_nerf.publish.export import archive_export

            files = archive_export(args.asset, metadata, annotations, _json_file(args.tours, "tours", list),
                                   copy_photos=not args.no_photos, up=up)
            written = _write(out, files, args.force)
        else:
            from heritage_nerf.publish.export import site_files, site_zip

            meta = metadata if metadata is not None else {"title": Path(args.asset).resolve().name}
            tours = _json_file(args.tours, "tours", list)
            if out.suffix.lower() == ".zip":
                written = write_file(out, site_zip(args.asset, meta, annotations or [], up=args.up,
                                                    tours=tours, base_url=args.base_url), args.force)
            else:
                written = write_tree(out, site_files(args.asset, meta, annotations or [], up=args.up,
                                                       tours=tours, base_url=args.base_url), args.force)
    except (ExportError, PublishError) as e:
        raise UsageError(str(e)) from None
    size = sum(p.stat().st_size for p in written.rglob("*") if p.is_file()) if written.is_dir() \
        else written.stat().st_size
    print(f"exported {args.format}: {written} ({size / 1e6:.2f} MB)")
    if args.format == "web" and written.is_dir():
        print(f"view it: cd {written} && python3 -m http.server 8000  # then open http://127.0.0.1:8000/")
    return 0
