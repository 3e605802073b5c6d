"""``hnerf`` entry point: dispatches to one module per subcommand.

Each subcommand module exposes ``register(subparsers)`` (adds its parser and sets ``func``) and
does its work in a ``run(args) -> int`` function. Errors the user can fix (a wrong path, an empty
dataset, an unknown preset) are raised as :class:`UsageError` or :class:`SceneError` anywhere below
and become one line on stderr with exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Subcommands in the order ``hnerf --help`` lists them; each is ``heritage_nerf.cli.<name>``.
COMMANDS = ["process", "train", "eval", "render", "bake", "view", "export", "scale", "compare", "serve", "worker",
            "users"]


from heritage_nerf.cli.errors import UsageError  # noqa: E402  (re-exported for subcommands)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hnerf",
        description="Turn posed photos of a heritage object into a real-time neural mesh.",
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"heritage_nerf.cli.{name}")
        except ModuleNotFoundError as e:  # a subcommand whose module is not written yet
            if e.name == f"heritage_nerf.cli.{name}":
                continue
            raise
        mod.register(sub)
    return parser


def _version() -> str:
    from heritage_nerf import __version__

    return f"hnerf {__version__}"


def main(argv: list[str] | None = None) -> int:
    from heritage_nerf.data.scene import SceneError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (UsageError, SceneError, FileNotFoundError) as e:
        print(f"hnerf {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hnerf {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
