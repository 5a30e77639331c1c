# FE model of the specimen test (issue 21): per formulation, the calibrated material in an
# axisymmetric FE model of its cyclic test between rigid platens. Bias of the homogeneous
# assumption per cycle, FE-corrected calibration, FE fields on the micro-CT grid. Settings:
# config["fe"] (defaults in config/schema/config.schema.json).
import re

from pipeline import InputError
from pipeline.workflow import COMPAX

_FE_LISTED = config["fe"]["formulations"]
FE_FORMULATIONS = CALIBRATED_FORMULATIONS if _FE_LISTED is None else list(_FE_LISTED)
for _name in FE_FORMULATIONS:
    if _name not in CALIBRATED_FORMULATIONS:
        raise InputError(
            f"fe.formulations: '{_name}' is not calibrated (calibrated: "
            f"{', '.join(CALIBRATED_FORMULATIONS) or 'none'})",
            workflow.configfiles[0],
        )


rule fe_specimen:
    input:
        calibration=rules.calibrate_formulation.output.result,
        curves=_curves(_FIT_KINDS),
        sheets=CONFIG_FILES,
    output:
        curves=f"{RESULTS}/fe/{{formulation}}/curves.nc",
        fields=f"{RESULTS}/fe/{{formulation}}/fields.nc",
        vtu=directory(f"{RESULTS}/fe/{{formulation}}/vtu"),
        bias=report(
            f"{RESULTS}/fe/{{formulation}}/bias.csv",
            caption="captions/fe_bias.rst",
            category="FE specimen model",
            labels={"formulation": "{formulation}", "table": "bias of the homogeneous model"},
        ),
        corrected=report(
            f"{RESULTS}/fe/{{formulation}}/corrected_parameters.csv",
            caption="captions/fe_correction.rst",
            category="FE specimen model",
            labels={"formulation": "{formulation}", "table": "FE-corrected calibration"},
        ),
        history=f"{RESULTS}/fe/{{formulation}}/correction_history.csv",
        corrected_result=f"{RESULTS}/fe/{{formulation}}/corrected_result.json",
        correction=f"{RESULTS}/fe/{{formulation}}/correction.json",
        grid=report(
            f"{RESULTS}/fe/{{formulation}}/tessellation.nc",
            caption="captions/fe_grid.rst",
            category="FE specimen model",
            labels={"formulation": "{formulation}", "table": "FE fields on the CT grid"},
        ),
    log:
        f"{RESULTS}/logs/fe/{{formulation}}.log",
    wildcard_constraints:
        formulation="|".join(map(re.escape, FE_FORMULATIONS)) or "$^",
    params:
        args=lambda wc, input, output: ["fe-specimen", "--config", workflow.configfiles[0],
                                        "--formulation", wc.formulation, "--results", RESULTS,
                                        "--calibration", input.calibration, "--no-progress",
                                        "--out-dir", Path(output.bias).parent],
    shell:
        COMPAX


rule fe:
    input:
        expand(rules.fe_specimen.output, formulation=FE_FORMULATIONS),
