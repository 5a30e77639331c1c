# Calibration (Ch. 5.4, 6.2): per formulation, fit the endochronic-damage model to its
# virgin cyclic + monotonic tests, validate it on its unloading tests not used in the fit
# (Ch. 5.4.4) and run the sensitivity study (Ch. 5.5). Settings: config["calibration"]
# (defaults in config/schema/config.schema.json, filled in by the Snakefile's validate).
from pipeline.workflow import COMPAX

_CALIBRATION = config["calibration"]
_FIT_KINDS = _CALIBRATION["fit_kinds"]
_VIRGIN = TESTS[TESTS["state"] == "virgin"]
_FORMULATION_OF = SPECIMENS["formulation"].to_dict()


def _tests_of(formulation, kinds):
    rows = _VIRGIN[_VIRGIN["kind"].isin(kinds)]
    return [t for t, s in zip(rows.index, rows["specimen_id"]) if _FORMULATION_OF[s] == formulation]


CALIBRATED_FORMULATIONS = [
    f for f in FORMULATIONS["formulations"]
    if _tests_of(f, _FIT_KINDS) and _tests_of(f, ["cyclic"])
]


def _curves(kinds):
    return lambda wc: expand(f"{RESULTS}/tests/{{test}}/curve.nc",
                             test=_tests_of(wc.formulation, kinds))


rule calibrate_formulation:
    input:
        curves=_curves(_FIT_KINDS),
        sheets=CONFIG_FILES,
    output:
        result=f"{RESULTS}/calibration/{{formulation}}/fit/result.json",
        parameters=f"{RESULTS}/calibration/{{formulation}}/fit/parameters.csv",
        per_test=f"{RESULTS}/calibration/{{formulation}}/fit/per_test.csv",
        starts=f"{RESULTS}/calibration/{{formulation}}/fit/starts.csv",
        curves=f"{RESULTS}/calibration/{{formulation}}/fit/curves.csv",
        cycles=f"{RESULTS}/calibration/{{formulation}}/fit/cycles.csv",
    log:
        f"{RESULTS}/logs/calibration/{{formulation}}-fit.log",
    params:
        args=lambda wc, output: ["calibrate", "--config", workflow.configfiles[0],
                                 "--formulation", wc.formulation, "--results", RESULTS,
                                 "--out-dir", Path(output.result).parent],
    shell:
        COMPAX


rule validate_calibration:
    input:
        result=rules.calibrate_formulation.output.result,
        curves=_curves(_CALIBRATION["validate_kinds"]),
        sheets=CONFIG_FILES,
    output:
        validation=f"{RESULTS}/calibration/{{formulation}}/validation/validation.csv",
        curves=f"{RESULTS}/calibration/{{formulation}}/validation/curves.csv",
    log:
        f"{RESULTS}/logs/calibration/{{formulation}}-validation.log",
    params:
        args=lambda wc, input, output: ["validate-calibration", "--config",
                                        workflow.configfiles[0], "--formulation", wc.formulation,
                                        "--results", RESULTS, "--calibration", input.result,
                                        "--out-dir", Path(output.validation).parent],
    shell:
        COMPAX


rule calibration_sensitivity:
    input:
        result=rules.calibrate_formulation.output.result,
        sheets=CONFIG_FILES,
    output:
        oat_curves=f"{RESULTS}/calibration/{{formulation}}/sensitivity/oat_curves.csv",
        oat_peaks=f"{RESULTS}/calibration/{{formulation}}/sensitivity/oat_peaks.csv",
        sobol=f"{RESULTS}/calibration/{{formulation}}/sensitivity/sobol.csv",
    log:
        f"{RESULTS}/logs/calibration/{{formulation}}-sensitivity.log",
    params:
        args=lambda wc, input, output: ["sensitivity", "--config", workflow.configfiles[0],
                                        "--formulation", wc.formulation, "--results", RESULTS,
                                        "--calibration", input.result,
                                        "--out-dir", Path(output.sobol).parent],
    shell:
        COMPAX


rule calibration:
    input:
        expand(rules.calibrate_formulation.output, formulation=CALIBRATED_FORMULATIONS),
        expand(rules.validate_calibration.output, formulation=CALIBRATED_FORMULATIONS),
        expand(rules.calibration_sensitivity.output, formulation=CALIBRATED_FORMULATIONS),
