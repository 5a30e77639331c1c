"""The ``compax`` command line.

Each stage registers its sub-commands here; Snakemake rules call these sub-commands so
that a rule never builds a shell string from config values.

One error boundary serves every sub-command. Bad input (:class:`pipeline.InputError`,
and any OS error on a named file: missing, a folder, no permission, already there) is
printed as one line on stderr with exit code 2; a warning that a library raised about the
input is added to that line. Anything else is an internal error: one line asking to
report it, exit code 1, and the traceback appended to the job log (``$COMPAX_LOG``, or a
file in the temporary folder that the line names), never to the terminal.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

from pipeline import InputError, __version__
from pipeline.io._files import cause

# Modules that define ``register(subparsers)``; each adds its own sub-commands and sets
# ``func`` on its parsers. Imported lazily so that ``compax --help`` stays fast.
_COMMAND_MODULES: tuple[str, ...] = (
    "pipeline._cli_tests",
    "pipeline._cli_report",
    "pipeline._cli_contact",
    "pipeline._cli_calibration",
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
    """Entry point of the ``compax`` console script; returns the exit code.

    0 on success, 2 for bad input, 1 for an internal error (see the module docstring).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int | None] = args.func
    name = f"compax {args.command}"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            code = int(func(args) or 0)
        except InputError as error:
            print(f"{name}: error: {error}{_warned(caught)}", file=sys.stderr)
            return 2
        except OSError as error:
            if error.filename is None:
                return _internal(name, error, caught)
            problem = InputError(cause(error), error.filename)
            print(f"{name}: error: {problem}{_warned(caught)}", file=sys.stderr)
            return 2
        except Exception as error:  # the boundary: anything else is a bug of compax
            return _internal(name, error, caught)
    for warning in caught:
        print(f"{name}: warning: {_one_line(warning)}", file=sys.stderr)
    return code


def _one_line(warning: warnings.WarningMessage) -> str:
    text = " ".join(str(warning.message).split())
    text = text if len(text) <= 300 else text[:297] + "..."
    module = Path(warning.filename).parent.name or Path(warning.filename).stem
    return f"{text} ({warning.category.__name__} from {module})"


def _warned(caught: list[warnings.WarningMessage]) -> str:
    """The warnings raised while reading bad input, as an ending of its one-line error."""
    if not caught:
        return ""
    more = f" and {len(caught) - 1} more" if len(caught) > 1 else ""
    return f" [warned: {_one_line(caught[0])}{more}]"


def _internal(name: str, error: BaseException, caught: list[warnings.WarningMessage]) -> int:
    """Append the traceback to the job log and print one line naming it; exit code 1."""
    log = os.environ.get("COMPAX_LOG") or str(
        Path(tempfile.gettempdir()) / f"compax-{os.getpid()}.log"
    )
    with open(log, "a", encoding="utf-8") as handle:
        handle.write(f"{name}: internal error\n")
        handle.writelines(f"warning: {_one_line(w)}\n" for w in caught)
        handle.write("".join(traceback.format_exception(error)))
    print(
        f"{name}: internal error: {type(error).__name__}: {cause(error)}; please report it "
        f"to the compax maintainers with the traceback in {log}",
        file=sys.stderr,
    )
    return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
