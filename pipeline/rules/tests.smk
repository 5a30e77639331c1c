# Mechanical tests: raw machine export -> nominal curve, per-cycle metrics, test summary.
import re

from pipeline.workflow import compax

CYCLIC_TESTS = TESTS.index[TESTS["kind"] == "cyclic"].tolist()
OTHER_TESTS = TESTS.index[TESTS["kind"] != "cyclic"].tolist()


def _ids_regex(ids):
    return "|".join(re.escape(i) for i in ids) if ids else "$^"



rule reduce_cyclic_test:
    input:
        raw=lambda wc: TESTS.loc[wc.test, "path"],
        sheets=CONFIG_FILES,
    output:
        curve=f"{RESULTS}/tests/{{test}}/curve.nc",
        summary=f"{RESULTS}/tests/{{test}}/summary.json",
        cycles=f"{RESULTS}/tests/{{test}}/cycles.csv",
    log:
        f"{RESULTS}/logs/tests/{{test}}.log",
    wildcard_constraints:
        test=_ids_regex(CYCLIC_TESTS),
    params:
        config=workflow.configfiles[0],
    run:
        compax(["reduce-test", "--config", params.config, "--test", wildcards.test,
                "--out-dir", Path(output.summary).parent], log[0])


rule reduce_test:
    input:
        raw=lambda wc: TESTS.loc[wc.test, "path"],
        sheets=CONFIG_FILES,
    output:
        curve=f"{RESULTS}/tests/{{test}}/curve.nc",
        summary=f"{RESULTS}/tests/{{test}}/summary.json",
    log:
        f"{RESULTS}/logs/tests/{{test}}.log",
    wildcard_constraints:
        test=_ids_regex(OTHER_TESTS),
    params:
        config=workflow.configfiles[0],
    run:
        compax(["reduce-test", "--config", params.config, "--test", wildcards.test,
                "--out-dir", Path(output.summary).parent], log[0])


rule summarize_tests:
    input:
        summaries=expand(f"{RESULTS}/tests/{{test}}/summary.json", test=TESTS.index),
        cycles=expand(f"{RESULTS}/tests/{{test}}/cycles.csv", test=CYCLIC_TESTS),
        sheets=CONFIG_FILES,
    output:
        tests=f"{RESULTS}/tests/summary.csv",
        levels=f"{RESULTS}/tests/strain_levels.csv",
        ageing=f"{RESULTS}/tests/ageing.csv",
    log:
        f"{RESULTS}/logs/tests/summary.log",
    params:
        config=workflow.configfiles[0],
    run:
        compax(["summarize-tests", "--config", params.config,
                "--results", f"{RESULTS}/tests"], log[0])
