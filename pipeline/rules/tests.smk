# Mechanical tests: raw machine export -> nominal curve, per-cycle metrics, test summary.
import re

from pipeline.workflow import COMPAX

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
        cycles=report(
            f"{RESULTS}/tests/{{test}}/cycles.csv",
            caption="captions/cycles.rst",
            category="Mechanical tests",
            labels={"test": "{test}", "table": "per-cycle metrics"},
        ),
    log:
        f"{RESULTS}/logs/tests/{{test}}.log",
    wildcard_constraints:
        test=_ids_regex(CYCLIC_TESTS),
    params:
        args=lambda wc, output: ["reduce-test", "--config", workflow.configfiles[0],
                                 "--test", wc.test, "--out-dir", Path(output.summary).parent],
    shell:
        COMPAX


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
        args=lambda wc, output: ["reduce-test", "--config", workflow.configfiles[0],
                                 "--test", wc.test, "--out-dir", Path(output.summary).parent],
    shell:
        COMPAX


rule summarize_tests:
    input:
        summaries=expand(f"{RESULTS}/tests/{{test}}/summary.json", test=TESTS.index),
        cycles=expand(f"{RESULTS}/tests/{{test}}/cycles.csv", test=CYCLIC_TESTS),
        sheets=CONFIG_FILES,
    output:
        tests=report(
            f"{RESULTS}/tests/summary.csv",
            caption="captions/summary.rst",
            category="Mechanical tests",
            labels={"test": "all", "table": "test summary"},
        ),
        levels=report(
            f"{RESULTS}/tests/strain_levels.csv",
            caption="captions/strain_levels.rst",
            category="Mechanical tests",
            labels={"test": "all", "table": "cyclic strain levels (Ch. 4.3)"},
        ),
        ageing=report(
            f"{RESULTS}/tests/ageing.csv",
            caption="captions/ageing.rst",
            category="Mechanical tests",
            labels={"test": "all", "table": "virgin vs aged (Ch. 4.4.2)"},
        ),
    log:
        f"{RESULTS}/logs/tests/summary.log",
    params:
        args=["summarize-tests", "--config", workflow.configfiles[0],
              "--results", f"{RESULTS}/tests"],
    shell:
        COMPAX
