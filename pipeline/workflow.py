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

from pipeline.config import SHEETS, check_unique_ids, read_sheet, read_tsv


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
    path: str | Path, schema: str, sheet: str, validate: Callable[..., Any]
) -> pd.DataFrame:
    """Read a TSV sheet and validate it with Snakemake's ``validate``.

    Snakemake reports a failing row by its position only; on failure the sheet is
    checked again by :func:`pipeline.config.read_sheet` against the same schema, whose
    error names the file, the row id and the field.
    """
    id_column = SHEETS[sheet][1]
    frame = read_tsv(path, id_column)
    try:
        validate(frame, schema)
    except Exception:  # snakemake's WorkflowError; explain it, or re-raise as it is
        read_sheet(path, sheet)
        raise
    check_unique_ids(frame, id_column, path)
    return frame.set_index(id_column, drop=False)
