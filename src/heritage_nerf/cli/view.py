"""``hnerf view``: serve the web viewer and a baked asset, print the URL, serve until Ctrl-C."""

from __future__ import annotations

import sys

from heritage_nerf.cli.main import UsageError


def register(sub) -> None:
    p = sub.add_parser("view", help="view a baked asset in the browser",
                       description="Serve the real-time web viewer with a baked asset and print the "
                                   "URL to open. Measurements saved in the viewer go to the asset's "
                                   "measurements.json (the format of the platform's export). Ctrl-C stops it.")
    p.add_argument("asset", metavar="ASSET_DIR", help="directory written by hnerf bake")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000; 0: any free port)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1, this machine only)")
    p.add_argument("--read-only", action="store_true",
                   help="never write to the asset folder (saved measurements are shown, not saved)")
    p.add_argument("--verbose", action="store_true", help="log every request")
    p.set_defaults(func=run)


def run(args) -> int:
    from heritage_nerf.viewer import ViewerError, serve

    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port {args.port}: give a port in 0..65535")
    try:
        server = serve(args.asset, args.host, args.port, verbose=args.verbose, writable=not args.read_only)
    except ViewerError as e:
        raise UsageError(str(e)) from None
    print(f"serving {server.asset_dir} at {server.url}  (Ctrl-C to stop)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
    finally:
        server.shutdown()
    return 0
