"""Glue between the Snakefile and the compax command line.

Rules never build shell strings from config values: they call :func:`compax` with an
argument list, which runs the ``compax`` command line in a subprocess (no shell) with
its output in the rule's log.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from pipeline._errors import InputError
from pipeline.config import check_unique_ids


def compax(args: Sequence[Any], log: str | Path) -> None:
    """Run ``compax *args`` in a subprocess with stdout and stderr in ``log``.

    Raises
    ------
    RuntimeError
        The command failed; the message carries the last line of the log (the one-line
        error of the command line) so Snakemake shows it without opening the log.
    """
    argv = [sys.executable, "-m", "pipeline.cli", *map(str, args)]
    Path(log).parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w", encoding="utf-8") as handle:
        code = subprocess.run(argv, stdout=handle, stderr=subprocess.STDOUT, check=False)
    if code.returncode != 0:
        lines = Path(log).read_text(encoding="utf-8").strip().splitlines()
        last = lines[-1] if lines else "(no output)"
        raise RuntimeError(f"compax {args[0]} failed (exit {code.returncode}): {last}")


def read_validated_sheet(
    path: str | Path, schema: str, id_column: str, validate: Callable[..., Any]
) -> pd.DataFrame:
    """Read a TSV sheet and validate it with Snakemake's ``validate``.

    Snakemake reports the failing row by its position only; this wraps its error so the
    message names the file, the row id and the field.
    """
    try:
        frame = pd.read_csv(path, sep="\t", dtype={id_column: str})
    except FileNotFoundError:
        raise InputError("file not found", path) from None
    try:
        validate(frame, schema)
    except Exception as error:  # snakemake.exceptions.WorkflowError wrapping jsonschema's
        cause = next((a for a in getattr(error, "args", ()) if hasattr(a, "absolute_path")), None)
        if cause is None:
            raise
        field = ".".join(map(str, cause.absolute_path)) or "(row)"
        row = str(error.args[0]).split("row ", 1)[-1].split(" ", 1)[0]
        row_id = frame[id_column].iloc[int(row)] if row.isdigit() else row
        raise InputError(f"row '{row_id}': field '{field}': {cause.message}", path) from None
    check_unique_ids(frame, id_column, path)
    return frame.set_index(id_column, drop=False)
