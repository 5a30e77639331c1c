"""Glue between the Snakefile and the compax command line.

Rules never build shell strings from config values: their ``shell:`` is :data:`COMPAX`,
which runs the ``compax`` command line on the rule's argument list, each element quoted by
Snakemake, with its output in the rule's log.
"""

from __future__ import annotations

import shlex
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

from pipeline.config import SHEETS, check_unique_ids, read_sheet, read_tsv

#: The shell command of every rule: ``compax`` with the rule's ``params.args``, a list that
#: Snakemake quotes element by element (no config value is ever parsed by the shell). The
#: command's stdout and stderr go to the rule's log, which is also ``$COMPAX_LOG`` (where
#: an internal error's traceback goes); on failure the last line of the log, the one-line
#: compax error, is printed with the log's path, so Snakemake shows the message and no
#: Python frames.
COMPAX = (
    ": > {log:q}; COMPAX_LOG={log:q} "
    + shlex.quote(sys.executable)
    + " -m pipeline.cli {params.args:q} >> {log:q} 2>&1"
    " || {{ code=$?; printf '%s (log: %s)\\n' \"$(tail -n 1 {log:q})\" {log:q} >&2; exit $code; }}"
)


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
