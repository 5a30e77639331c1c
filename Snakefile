# compax workflow: mechanical tests -> per-cycle metrics -> comparison report.
# Thin by design: load and validate the configuration, then include one rule file per stage.
from pathlib import Path

import pandas as pd
import yaml
from snakemake.utils import min_version, validate

from pipeline.config import check_consistency
from pipeline.workflow import read_validated_sheet

min_version("8.10")

configfile: "config/config.yaml"


validate(config, "config/schema/config.schema.json")

SPECIMENS = read_validated_sheet(config["specimens"], "config/schema/specimens.schema.json", "specimen_id", validate)
TESTS = read_validated_sheet(config["tests"], "config/schema/tests.schema.json", "test_id", validate)
SCANS = read_validated_sheet(config["scans"], "config/schema/scans.schema.json", "scan_id", validate)
FORMULATIONS = yaml.safe_load(Path(config["formulations"]).read_text())
check_consistency(config, SPECIMENS, TESTS, SCANS, FORMULATIONS)

RESULTS = config["results"]
CONFIG_FILES = [workflow.configfiles[0], config["specimens"], config["tests"], config["scans"], config["formulations"]]


include: "pipeline/rules/tests.smk"
include: "pipeline/rules/report.smk"


rule all:
    input:
        rules.report.output,
    default_target: True
