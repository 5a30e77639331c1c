"""The ``compax`` command line.

Each stage registers its sub-commands here; Snakemake rules call these sub-commands so
that a rule never builds a shell string from config values. Bad input raises
:class:`pipeline.InputError`, which is printed as one line on stderr with exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from pipeline import InputError, __version__

# Modules that define ``register(subparsers)``; each adds its own sub-commands and sets
# ``func`` on its parsers. Imported lazily so that ``compax --help`` stays fast.
_COMMAND_MODULES: tuple[str, ...] = (
    "pipeline._cli_tests",
    "pipeline._cli_report",
    "pipeline._cli_contact",
    "pipeline._cli_calibration",
    "pipeline._cli_fe",
    "pipeline.ct._cli",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered sub-command."""
    import importlib

    parser = argparse.ArgumentParser(
        prog="compax",
        description="compax: micro-CT and mechanical-test pipeline and endochronic-damage "
        "calibration workbench for particle-binder composites.",
    )
    parser.add_argument("--version", action="version", version=f"compax {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``compax`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int | None] = args.func
    try:
        return int(func(args) or 0)
    except InputError as error:
        print(f"compax {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
