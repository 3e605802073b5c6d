"""The CLI's error type (its own module, so ``python -m heritage_nerf.cli.main`` and imports agree)."""


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit code 2."""
