# The HTML comparison report: a self-contained folder results/report/ (index.html + figures).


rule report:
    input:
        tests=rules.summarize_tests.output,
        contact=rules.contact_figures.output,
        packing=rules.packing_figures.output,
        plastic=rules.plastic_compaction.output,
        calibration=rules.calibration.input,
        ct=rules.ct_all.input,
        fe=rules.fe.input,
        curves=expand(f"{RESULTS}/tests/{{test}}/curve.nc", test=TESTS.index),
        sheets=CONFIG_FILES,
    output:
        report(
            directory(f"{RESULTS}/report"),
            htmlindex="index.html",
            caption="captions/report.rst",
            category="Comparison report",
        ),
    log:
        f"{RESULTS}/logs/report.log",
    params:
        args=lambda wc, output: ["report", "--config", workflow.configfiles[0],
                                 "--results", RESULTS, "--out", output[0]],
    shell:
        COMPAX
