"""The ``compax`` command line.

One private module per stage (``_mechanical``, ``_calibration``, ``_ct``, ``_fe``,
``_contact``, ``_report``) registers that stage's sub-commands: thin argparse wrappers
that call the stage's public functions (:mod:`pipeline.mechanical`,
:mod:`pipeline.calibration`, :mod:`pipeline.ct.stage`, :mod:`pipeline.fe`,
:mod:`pipeline.report`). Snakemake rules call these sub-commands so that a rule never
builds a shell string from config values.

One error boundary serves every sub-command. Bad input (:class:`pipeline.InputError`,
and any OS error on a named file: missing, a folder, no permission, already there) is
printed as one line on stderr with exit code 2; a warning that a library raised about the
input (a Python warning or a logged warning, as tifffile gives for a truncated file) is
added to that line, and printed as a warning line after a command that succeeds.
Anything else is an internal error: one line asking to report it, exit code 1, and the
traceback appended to the job log (``$COMPAX_LOG``, or a file in the temporary folder that
the line names), never to the terminal.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

from pipeline import InputError, __version__
from pipeline.io import cause

# Modules that define ``register(subparsers)``; each adds its own sub-commands and sets
# ``func`` on its parsers. Imported lazily so that ``compax --help`` stays fast.
_COMMAND_MODULES: tuple[str, ...] = (
    "pipeline.cli._mechanical",
    "pipeline.cli._report",
    "pipeline.cli._contact",
    "pipeline.cli._calibration",
    "pipeline.cli._fe",
    "pipeline.cli._ct",
)


def add_progress_option(parser: argparse.ArgumentParser, what: str) -> None:
    """Add ``--progress/--no-progress`` (default on): progress bars of ``what`` on stderr."""
    parser.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=True,
        help=f"progress bars of {what} on stderr (default: on)",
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
    logged = _Logged()
    root = logging.getLogger()
    root.addHandler(logged)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("default")
            try:
                code = int(func(args) or 0)
            except InputError as error:
                notes = _notes(caught, logged)
                print(f"{name}: error: {error}{_warned(notes)}", file=sys.stderr)
                return 2
            except OSError as error:
                if error.filename is None:
                    return _internal(name, error, _notes(caught, logged))
                problem = InputError(cause(error), error.filename)
                notes = _notes(caught, logged)
                print(f"{name}: error: {problem}{_warned(notes)}", file=sys.stderr)
                return 2
            except Exception as error:  # the boundary: anything else is a bug of compax
                return _internal(name, error, _notes(caught, logged))
    finally:
        root.removeHandler(logged)
    for note in _notes(caught, logged):
        print(f"{name}: warning: {note}", file=sys.stderr)
    return code


class _Logged(logging.Handler):
    """Collects the warnings that libraries log (tifffile logs rather than warns)."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.notes: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.notes.append(f"{_shorten(record.getMessage())} (logged by {record.name})")


def _shorten(text: str) -> str:
    text = " ".join(text.split())
    return text if len(text) <= 300 else text[:297] + "..."


def _notes(caught: list[warnings.WarningMessage], logged: _Logged) -> list[str]:
    """One line per warning raised or logged while the command ran."""
    warned = [
        f"{_shorten(str(w.message))} ({w.category.__name__} from "
        f"{Path(w.filename).parent.name or Path(w.filename).stem})"
        for w in caught
    ]
    return warned + logged.notes


def _warned(notes: list[str]) -> str:
    """The warnings raised while reading bad input, as an ending of its one-line error."""
    if not notes:
        return ""
    more = f" and {len(notes) - 1} more" if len(notes) > 1 else ""
    return f" [warned: {notes[0]}{more}]"


def _internal(name: str, error: BaseException, notes: list[str]) -> int:
    """Append the traceback to the job log and print one line naming it; exit code 1."""
    log = os.environ.get("COMPAX_LOG") or str(
        Path(tempfile.gettempdir()) / f"compax-{os.getpid()}.log"
    )
    with open(log, "a", encoding="utf-8") as handle:
        handle.write(f"{name}: internal error\n")
        handle.writelines(f"warning: {note}\n" for note in notes)
        handle.write("".join(traceback.format_exception(error)))
    print(
        f"{name}: internal error: {type(error).__name__}: {cause(error)}; please report it "
        f"to the compax maintainers with the traceback in {log}",
        file=sys.stderr,
    )
    return 1
