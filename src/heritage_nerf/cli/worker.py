"""``hnerf worker``: run platform jobs from the queue (on this or another machine)."""

from __future__ import annotations

import logging

from heritage_nerf.cli.errors import UsageError
from heritage_nerf.cli.serve import add_common, config_from


def register(sub) -> None:
    p = sub.add_parser("worker", help="run platform jobs from the queue (another machine: --queue redis://...)",
                       description="Take jobs from the platform queue and run them, one at a time, until "
                                   "Ctrl-C (the running job checkpoints and goes back to the queue).")
    add_common(p)
    p.add_argument("--device", default="auto",
                   help="auto, cpu or cuda (a cuda worker also takes the jobs that asked for cuda)")
    p.add_argument("--threads", type=int, default=0, help="torch threads (default: torch's)")
    p.add_argument("--parent-pid", type=int, default=None, help="stop when this process is gone (hnerf serve)")
    p.set_defaults(func=run)


def run(args) -> int:
    from heritage_nerf.server.worker import run_worker

    logging.basicConfig(level=logging.INFO, format="%(asctime)s worker %(levelname)s %(message)s")
    if args.device not in ("auto", "cpu") and not args.device.startswith("cuda"):
        raise UsageError(f"--device {args.device!r}: use auto, cpu or cuda")
    from heritage_nerf.server.config import ConfigError

    cfg = config_from(args)
    try:
        return run_worker(cfg, args.device, args.parent_pid, args.threads)
    except ConfigError as e:
        raise UsageError(str(e)) from None
