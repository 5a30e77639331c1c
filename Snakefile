# compax workflow: mechanical tests -> per-cycle metrics -> calibration; micro-CT scans ->
# segmentation -> radial tessellation -> scan comparison; contact-law curves; comparison report.
# Thin by design: load and validate the configuration, then include one rule file per stage.
from pathlib import Path

from snakemake.utils import min_version, validate

from pipeline.config import check_consistency, read_yaml
from pipeline.workflow import read_validated_sheet

min_version("8.10")

configfile: "config/config.yaml"


SCHEMAS = Path(workflow.basedir) / "config" / "schema"
validate(config, str(SCHEMAS / "config.schema.json"))

SPECIMENS = read_validated_sheet(
    config["specimens"], str(SCHEMAS / "specimens.schema.json"), "specimens", validate
)
TESTS = read_validated_sheet(
    config["tests"], str(SCHEMAS / "tests.schema.json"), "tests", validate
)
SCANS = read_validated_sheet(
    config["scans"], str(SCHEMAS / "scans.schema.json"), "scans", validate
)
FORMULATIONS = read_yaml(config["formulations"])
check_consistency(config, SPECIMENS, TESTS, SCANS, FORMULATIONS)

RESULTS = config["results"]
CONFIG_FILES = [
    workflow.configfiles[0],
    config["specimens"],
    config["tests"],
    config["scans"],
    config["formulations"],
]


include: "pipeline/rules/tests.smk"
include: "pipeline/rules/calibration.smk"
include: "pipeline/rules/ct.smk"
include: "pipeline/rules/contact.smk"
include: "pipeline/rules/fe.smk"
include: "pipeline/rules/report.smk"


rule all:
    input:
        rules.report.output,
    default_target: True
