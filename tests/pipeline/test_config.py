"""Configuration and sheet validation: clear messages naming the file, row and field."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from snakemake.utils import validate

from pipeline import InputError
from pipeline.config import load_config, read_sheet
from pipeline.workflow import read_validated_sheet

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture()
def config_dir(tmp_path, monkeypatch):
    shutil.copytree(REPO / "config", tmp_path / "config")
    monkeypatch.chdir(tmp_path)
    return tmp_path / "config"


def test_demo_config_is_valid(config_dir):
    cfg = load_config("config/config.yaml")
    assert len(cfg.specimens) == 17  # Tables 4.2-4.4
    assert set(cfg.specimens["formulation"]) == {"85-00", "85-15", "85-30"}
    assert cfg.specimen("85-15-05")["height_mm"] == pytest.approx(27.38)
    assert cfg.test("85-30-06")["strain_min"] == pytest.approx(0.10)
    assert cfg.formulation_of("85-30-07")["additive_content"] == pytest.approx(0.30)


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def test_bad_number_names_file_row_and_field(config_dir):
    _edit(config_dir / "specimens.tsv", "85-15-02\t85-15\t26.20", "85-15-02\t85-15\t-26.20")
    with pytest.raises(InputError) as info:
        load_config("config/config.yaml")
    message = str(info.value)
    assert "specimens.tsv" in message
    assert "85-15-02" in message and "height_mm" in message


def test_bad_kind_names_field(config_dir):
    _edit(config_dir / "tests.tsv", "virgin\tcyclic", "virgin\tcyclical")
    with pytest.raises(InputError, match=r"tests\.tsv.*85-00-05.*'kind'"):
        read_sheet("config/tests.tsv", "tests")


def test_cyclic_test_requires_levels(config_dir):
    _edit(config_dir / "tests.tsv", "0.09\t0.05\t20", "0.09\t\t20")
    with pytest.raises(InputError, match="strain_min"):
        read_sheet("config/tests.tsv", "tests")


def test_unknown_specimen(config_dir):
    _edit(config_dir / "tests.tsv", "85-15-01\t85-15-01", "85-15-01\t85-15-99")
    with pytest.raises(InputError, match=r"unknown specimen '85-15-99'"):
        load_config("config/config.yaml")


def test_unknown_formulation(config_dir):
    _edit(config_dir / "specimens.tsv", "85-30-01\t85-30", "85-30-01\t85-45")
    with pytest.raises(InputError, match=r"unknown formulation '85-45'"):
        load_config("config/config.yaml")


def test_duplicated_id(config_dir):
    path = config_dir / "specimens.tsv"
    lines = path.read_text().splitlines()
    path.write_text("\n".join([*lines, lines[1]]) + "\n")
    with pytest.raises(InputError, match="duplicated specimen_id: 85-00-01"):
        read_sheet(path, "specimens")


def test_missing_sheet(config_dir):
    (config_dir / "scans.tsv").unlink()
    with pytest.raises(
        InputError, match=r"scans.tsv: cannot read the sheet \(No such file or directory\)"
    ):
        load_config("config/config.yaml")


def test_snakemake_validate_wrapper_names_field(config_dir):
    _edit(
        config_dir / "specimens.tsv", "85-00-04\t85-00\t26.60\t25.71", "85-00-04\t85-00\t26.60\t0"
    )
    schema = str(REPO / "config/schema/specimens.schema.json")
    with pytest.raises(InputError) as info:
        read_validated_sheet("config/specimens.tsv", schema, "specimens", validate)
    assert "85-00-04" in str(info.value) and "diameter_mm" in str(info.value)


def test_bad_plastic_compaction_size_names_the_field(config_dir):
    with open(config_dir / "config.yaml", "a") as handle:
        handle.write("packing:\n  plastic:\n    particles: 2\n")
    with pytest.raises(InputError, match=r"config\.yaml: field 'packing\.plastic\.particles'"):
        load_config("config/config.yaml")


def _options(schema: dict, path: tuple = ()) -> list[tuple]:
    """Every option of the config schema below a top-level block, as a key path."""
    found = []
    for name, sub in schema.get("properties", {}).items():
        here = (*path, name)
        if path:
            found.append(here)
        found += _options(sub, here)
    return found


def test_every_option_has_a_documented_default_in_the_schema():
    import json

    schema = json.loads((REPO / "config/schema/config.schema.json").read_text())
    options = _options(schema)
    assert len(options) > 50
    for path in options:
        node = schema
        for key in path:
            node = node["properties"][key]
        assert "default" in node and node.get("description"), path


def test_load_config_fills_the_defaults_as_snakemake_validate(config_dir):
    """A config that sets only the sheets: the command line and the Snakefile resolve the
    same options, all from the schema."""
    import yaml

    from pipeline.config import schema_default

    (config_dir / "config.yaml").write_text(
        "specimens: config/specimens.tsv\ntests: config/tests.tsv\nscans: config/scans.tsv\n"
        "formulations: config/formulations.yaml\nresults: results\n"
    )
    resolved = load_config("config/config.yaml").config
    expected = yaml.safe_load((config_dir / "config.yaml").read_text())
    validate(expected, str(REPO / "config/schema/config.schema.json"))
    assert resolved == expected
    assert resolved["ct"]["drop_top"] == resolved["ct"]["drop_bottom"] == 2
    assert resolved["ct"]["tessellation"]["n_sectors"] == schema_default(
        "ct", "tessellation", "n_sectors"
    )
    assert schema_default("ct", "phantoms", "any-scan", "shape") == [48, 128, 128]


def test_command_line_defaults_are_the_schema_defaults():
    from pipeline.cli import build_parser
    from pipeline.config import schema_default

    parser = build_parser()
    outputs = ("labels", "thresholds", "summary", "histogram-png", "axial-png", "transverse-png")
    segment = parser.parse_args(["ct-segment", "s", *(f"--{k}=x" for k in outputs)])
    assert segment.drop_top == schema_default("ct", "drop_top")
    assert segment.drop_bottom == schema_default("ct", "drop_bottom")
    assert segment.method == schema_default("ct", "method")
    compare = parser.parse_args(["ct-compare", "a.nc", "--profiles-csv=p", "--differences-csv=d",
                                 "--figure-dir=f"])  # fmt: skip
    assert compare.n_boot == schema_default("ct", "comparison", "n_boot")
    assert compare.correlation_length_mm == schema_default(
        "ct", "comparison", "correlation_length_mm"
    )
    assert compare.rescans is None and schema_default("ct", "comparison", "rescans") == []
    plastic = parser.parse_args(["plastic-compaction", "--out", "o"])
    for key in ("particles", "seed", "target_density", "loading_steps", "unloading_steps"):
        assert getattr(plastic, key) == schema_default("packing", "plastic", key)
