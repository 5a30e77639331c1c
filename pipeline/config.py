"""Workflow configuration: config.yaml, the specimen/test/scan sheets and formulations.

The same JSON schemas in ``config/schema/`` validate the configuration in the Snakefile
(through Snakemake's ``validate``) and in the command line (through :mod:`jsonschema`),
so a bad sheet gives the same message either way: the file, the row, the field and the
rule it broke. ``config/schema/config.schema.json`` is also the single home of every
workflow default: Snakemake's ``validate`` fills them into ``config``, and
:func:`load_config` fills them in the same way, so rules and sub-commands read each option
without repeating its default (:func:`schema_default` gives one to a command-line flag,
and :func:`check_options` checks the flags of a block against the same schema).
"""

from __future__ import annotations

import copy
import functools
import io
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jsonschema
import pandas as pd
import yaml

from pipeline._errors import InputError
from pipeline.io._files import cause, read_text

SCHEMA_DIR = Path(__file__).resolve().parent.parent / "config" / "schema"

#: Sheet name -> (schema file, id column).
SHEETS = {
    "specimens": ("specimens.schema.json", "specimen_id"),
    "tests": ("tests.schema.json", "test_id"),
    "scans": ("scans.schema.json", "scan_id"),
}


def _schema(name: str, schema_dir: Path | None = None) -> dict:
    return json.loads(((schema_dir or SCHEMA_DIR) / name).read_text(encoding="utf-8"))


@functools.cache
def _config_schema() -> dict:
    return _schema("config.schema.json")


def schema_default(*keys: str) -> Any:
    """The default of a workflow option in ``config.schema.json``.

    ``keys`` is the option's path in the config, e.g. ``schema_default("ct", "drop_top")``;
    a key that the schema does not name (a phantom's name below ``ct.phantoms``) takes the
    schema of the block's ``additionalProperties``.
    """
    node = _config_schema()
    for key in keys:
        node = node.get("properties", {}).get(key) or node["additionalProperties"]
    return copy.deepcopy(node["default"])


def check_options(values: Mapping[str, Any], *keys: str) -> None:
    """Check the options of one config block, given on a command line, against the schema.

    ``keys`` is the block's path in the config, e.g. ``check_options(flags, "packing",
    "plastic")``; a bad value raises :class:`InputError` naming the field as the config's
    validation does (``field 'packing.plastic.particles': 2 is less than the minimum of 4``).
    """
    node = _config_schema()
    for key in keys:
        node = node["properties"][key]
    error = jsonschema.exceptions.best_match(
        jsonschema.Draft202012Validator(node).iter_errors(dict(values))
    )
    if error is not None:
        field = ".".join([*keys, *map(str, error.absolute_path)])
        raise InputError(f"field '{field}': {error.message}")


def _filling_defaults(validator_class: type) -> type:
    """``validator_class`` that also sets every missing ``default`` of the schema.

    The same extension as Snakemake's ``validate`` (after the jsonschema FAQ), so that
    the command line resolves a config exactly as the Snakefile does.
    """
    properties_validator = validator_class.VALIDATORS["properties"]

    def set_defaults(validator, properties, instance, schema):
        if isinstance(instance, dict):
            for name, subschema in properties.items():
                if "default" in subschema:
                    instance.setdefault(name, copy.deepcopy(subschema["default"]))
        yield from properties_validator(validator, properties, instance, schema)

    return jsonschema.validators.extend(validator_class, {"properties": set_defaults})


def schema_error_message(error: jsonschema.ValidationError) -> str:
    """One line naming the field and the rule a JSON-schema validation error broke."""
    field = ".".join(str(part) for part in error.absolute_path) or "(top level)"
    return f"field '{field}': {error.message}"


def read_yaml(path: str | Path) -> dict:
    """Read a YAML mapping, with a one-line error for a missing or malformed file."""
    path = Path(path)
    try:
        data = yaml.safe_load(read_text(path))
    except (OSError, UnicodeError) as error:
        raise InputError(f"cannot read the file ({cause(error)})", path) from None
    except yaml.YAMLError as error:
        where = getattr(error, "problem_mark", None)
        problem = getattr(error, "problem", None) or cause(error)
        at = f" at line {where.line + 1}, column {where.column + 1}" if where else ""
        raise InputError(f"not valid YAML: {problem}{at}", path) from None
    if not isinstance(data, dict):
        raise InputError("expected a YAML mapping at the top level", path)
    return data


def read_sheet(path: str | Path, sheet: str, schema_dir: Path | None = None) -> pd.DataFrame:
    """Read and validate a TSV sheet; the result is indexed by its id column.

    Raises
    ------
    InputError
        Missing file, duplicated ids, or a row that breaks the sheet's schema (the message
        names the row id and the field).
    """
    path = Path(path)
    schema_file, id_column = SHEETS[sheet]
    frame = read_tsv(path, id_column)
    frame.columns = [str(c).strip() for c in frame.columns]
    schema = _schema(schema_file, schema_dir)
    missing = [c for c in schema["required"] if c not in frame.columns]
    if missing:
        raise InputError(
            f"header line: missing column(s) {', '.join(missing)} (expected tab-separated "
            f"columns {', '.join(schema['properties'])})",
            path,
        )
    validator = jsonschema.Draft202012Validator(schema)
    for number, record in enumerate(frame.to_dict("records"), start=2):
        record = {k: _plain(v) for k, v in record.items() if not _missing(v)}
        error = jsonschema.exceptions.best_match(validator.iter_errors(record))
        if error is not None:
            row = record.get(id_column, f"line {number}")
            raise InputError(f"row '{row}' (line {number}): {schema_error_message(error)}", path)
    check_unique_ids(frame, id_column, path)
    return frame.set_index(id_column, drop=False)


def read_tsv(path: str | Path, id_column: str) -> pd.DataFrame:
    """A tab-separated sheet in UTF-8 or UTF-16 (Excel's "Unicode text"), unvalidated.

    Raises
    ------
    InputError
        The file cannot be read or decoded, is empty or is not tab-separated text.
    """
    try:
        text = read_text(path)
        return pd.read_csv(io.StringIO(text), sep="\t", dtype={id_column: str})
    except pd.errors.EmptyDataError:
        raise InputError("the sheet is empty (expected a header row)", path) from None
    except (OSError, UnicodeError, pd.errors.ParserError) as error:
        raise InputError(f"cannot read the sheet ({cause(error)})", path) from None


def check_unique_ids(frame: pd.DataFrame, id_column: str, path: str | Path) -> None:
    """Raise :class:`InputError` if a sheet repeats an id."""
    duplicated = frame[id_column][frame[id_column].duplicated()].tolist()
    if duplicated:
        raise InputError(f"duplicated {id_column}: {', '.join(map(str, duplicated))}", path)


def _missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _plain(value: Any) -> Any:
    return value.item() if hasattr(value, "item") else value


@dataclass(frozen=True)
class WorkflowConfig:
    """The resolved configuration of one workflow run."""

    path: Path
    config: dict
    specimens: pd.DataFrame
    tests: pd.DataFrame
    scans: pd.DataFrame
    formulations: dict

    def specimen(self, specimen_id: str) -> pd.Series:
        """The specimen sheet row of ``specimen_id``."""
        if specimen_id not in self.specimens.index:
            raise InputError(f"unknown specimen '{specimen_id}'", self.config["specimens"])
        return self.specimens.loc[specimen_id]

    def test(self, test_id: str) -> pd.Series:
        """The test sheet row of ``test_id``."""
        if test_id not in self.tests.index:
            raise InputError(f"unknown test '{test_id}'", self.config["tests"])
        return self.tests.loc[test_id]

    def formulation_of(self, specimen_id: str) -> dict:
        """The formulation entry of a specimen (mass fractions and model preset)."""
        return self.formulations["formulations"][self.specimen(specimen_id)["formulation"]]


def load_config(path: str | Path = "config/config.yaml") -> WorkflowConfig:
    """Load, validate and cross-check the workflow configuration.

    The defaults of ``config.schema.json`` are filled in, as Snakemake's ``validate``
    fills them. Sheet paths in the config are taken relative to the current directory
    (the workflow's working directory), as Snakemake does.
    """
    path = Path(path)
    config = read_yaml(path)
    validator = _filling_defaults(jsonschema.Draft202012Validator)
    error = jsonschema.exceptions.best_match(
        validator(_schema("config.schema.json")).iter_errors(config)
    )
    if error is not None:
        raise InputError(schema_error_message(error), path)
    specimens = read_sheet(config["specimens"], "specimens")
    tests = read_sheet(config["tests"], "tests")
    scans = read_sheet(config["scans"], "scans")
    formulations = read_yaml(config["formulations"])
    check_consistency(config, specimens, tests, scans, formulations)
    return WorkflowConfig(path, config, specimens, tests, scans, formulations)


def check_consistency(
    config: Mapping[str, Any],
    specimens: pd.DataFrame,
    tests: pd.DataFrame,
    scans: pd.DataFrame,
    formulations: Mapping[str, Any],
) -> None:
    """Cross-sheet checks: every reference names something that exists."""
    known = formulations.get("formulations", {})
    for sid, formulation in specimens["formulation"].items():
        if formulation not in known:
            raise InputError(
                f"specimen '{sid}': unknown formulation '{formulation}' "
                f"(known: {', '.join(sorted(known))})",
                config["specimens"],
            )
    for sheet, frame in (("tests", tests), ("scans", scans)):
        for row_id, specimen_id in frame["specimen_id"].items():
            if specimen_id not in specimens.index:
                raise InputError(
                    f"row '{row_id}': unknown specimen '{specimen_id}' "
                    f"(not in {config['specimens']})",
                    config[sheet],
                )
    cyclic = tests[tests["kind"] == "cyclic"]  # the schema gives these both levels
    bad = cyclic[cyclic["strain_min"] >= cyclic["strain_max"]] if len(cyclic) else cyclic
    if len(bad):
        raise InputError(
            f"row '{bad.index[0]}': strain_min must be below strain_max", config["tests"]
        )
